"""Pedestrian bodies in the MuJoCo scene: per person, one mocap body with a capsule per bone and
a sphere for the head.

The gait generator gives 16 joint positions per person; :meth:`PedestrianBodies.pose` moves each
mocap body to its person's root (on the floor) and places every capsule between its two joints
(geom z-axis along the bone) by writing the geoms' local poses, for all pedestrians in one
vectorised pass. Bone lengths and radii are per person: :meth:`set_bodies` writes them into the
compiled model (``geom_size`` and the bounding radius ``geom_rbound`` that collision and rays cull
with). Unused pedestrian slots are parked below the floor, where nothing can see or touch them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numba
import numpy as np

from proxemo_sim.gait.skeleton import BONES, JOINT_INDEX, BodyShape
from proxemo_sim.sim.arena import N_BONES, PEDESTRIAN_PREFIX
from proxemo_sim.sim.geometry import segment_distance2, segment_gap

_PARENT = np.array([p for p, _ in BONES])
_CHILD = np.array([c for _, c in BONES])
_HEAD = JOINT_INDEX["head"]
_NECK_BONE = [c for _, c in BONES].index(_HEAD)  # the bone that ends at the head joint
SHIN_BONES = np.array([float(c in (JOINT_INDEX["l_foot"], JOINT_INDEX["r_foot"])) for _, c in BONES])  # knee -> ankle
PARK_DEPTH = -50.0  # m: z of parked bodies


class PedestrianBodies:
    """Handles to every pedestrian body of a compiled scene, looked up by name once."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        mocap, geoms, bodies = [], [], []
        p = 0
        while (body := mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{PEDESTRIAN_PREFIX}{p}")) >= 0:
            names = [f"{PEDESTRIAN_PREFIX}{p}_bone{b}" for b in range(N_BONES)] + [f"{PEDESTRIAN_PREFIX}{p}_head"]
            geom_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names]
            if min(geom_ids) < 0 or model.body_mocapid[body] < 0:
                raise ValueError(f"pedestrian {p} is incomplete in the model: expected a mocap body with geoms {names}")
            mocap.append(int(model.body_mocapid[body]))
            geoms.append(geom_ids)
            bodies.append(body)
            p += 1
        self.capacity = p
        self.mocap = np.array(mocap, dtype=np.int64)  # (P,)
        self.body_ids = np.array(bodies, dtype=np.int64)
        self.geoms = np.array(geoms, dtype=np.int64).reshape(p, N_BONES + 1)  # (P, 16)
        self.active = 0
        self._geom_pos, self._geom_quat = model.geom_pos, model.geom_quat
        # A geom compiled with its body's frame is flagged "same frame" and MuJoCo then ignores its
        # local pose; these are posed through it every step.
        model.geom_sameframe[self.geoms.ravel()] = 0
        self._data = None
        self._mocap_arrays = ()
        self.head_offset = np.zeros(p)  # m beyond the head joint (skull base) along neck -> head
        self.shin_extension = np.zeros(p)  # m the shin capsules reach beyond the ankle joint (whole bodies)
        # The compiled collision masks, which culling (cull_far) switches off and restore_masks puts back.
        self.contype = model.body_contype[self.body_ids].copy()
        self.conaffinity = model.body_conaffinity[self.body_ids].copy()

    def bundle(self, data: mujoco.MjData, contact_range: float, cull_far: bool, solid_rounds: int = 0) -> BodiesBundle:
        """The arrays the compiled hooks pose and cull, for this model and ``data``, with the active
        count of now (build again after :meth:`set_bodies`); ``solid_rounds``: see :func:`body_overlap_moves`
        (0: people may overlap)."""
        m = self.model
        return BodiesBundle(self.head_offset, self.shin_extension, self.geoms, self.mocap, self.active, m.geom_pos,
                            m.geom_quat, data.mocap_pos, data.mocap_quat, PARK_DEPTH, self.body_ids, self.contype,
                            self.conaffinity, m.body_contype, m.body_conaffinity, float(contact_range) ** 2,
                            bool(cull_far), np.zeros(self.capacity, bool), m.geom_size, int(solid_rounds),
                            np.zeros((self.capacity, 2)))

    def geom_owner(self) -> dict[int, int]:
        """Map geom id -> pedestrian index, for contact and sensor classification."""
        return {int(g): i for i in range(self.capacity) for g in self.geoms[i]}

    def set_bodies(self, bodies: list[BodyShape], whole: bool = False) -> None:
        """Give the first ``len(bodies)`` slots these people's sizes; park the rest.

        ``whole`` (the v2 environments): every capsule keeps at least half its bone as its axis, so that
        the trunk and pelvis, whose radii exceed half their bones, show as a chest and hips instead of
        zero-length capsules (which MuJoCo does not draw), and each shin reaches the ankle height
        beyond the ankle joint, so that a planted foot stands on the floor. Without it (v0, v1) the
        capsules end at their joints, never below zero length."""
        if len(bodies) > self.capacity:
            raise ValueError(f"{len(bodies)} pedestrians requested but the scene has room for {self.capacity}")
        m = self.model
        for i, body in enumerate(bodies):
            extension = body.ankle_height if whole else 0.0
            half = 0.5 * (body.bone_lengths() + extension * SHIN_BONES)
            radii = body.limb_radii()
            bone_geoms = self.geoms[i, :N_BONES]
            # A capsule's half-length excludes its round ends: shorten by the radius so limbs meet
            # at the joints instead of overlapping past them, but never below zero (or half the bone).
            m.geom_size[bone_geoms, 0] = radii
            m.geom_size[bone_geoms, 1] = np.maximum(half - radii, 0.5 * half if whole else 0.0)
            self.shin_extension[i] = extension
            m.geom_rbound[bone_geoms] = m.geom_size[bone_geoms, 1] + radii
            head = self.geoms[i, N_BONES]
            m.geom_size[head, 0] = body.head_radius
            m.geom_rbound[head] = body.head_radius
            self.head_offset[i] = body.head_center_offset
        self.active = len(bodies)

    def pose(self, data: mujoco.MjData, joints: np.ndarray) -> None:
        """Place the active pedestrians' bodies from joints (active, 16, 3) and park the others."""
        n = self.active
        if joints.shape != (n, 16, 3):
            raise ValueError(f"expected joints of shape ({n}, 16, 3), got {joints.shape}")
        if joints.dtype != np.float64 or not joints.flags.c_contiguous:
            joints = np.ascontiguousarray(joints, dtype=np.float64)
        if data is not self._data:
            # The bindings build a new array object on every attribute access: keep the views.
            self._data = data
            self._mocap_arrays = (data.mocap_pos, data.mocap_quat)
        if not _pose_kernel(joints, self.head_offset, self.shin_extension, self.geoms, self.mocap, n, self._geom_pos,
                            self._geom_quat, *self._mocap_arrays, PARK_DEPTH):
            raise ValueError("pedestrian joints contain NaN or inf")


class BodiesBundle(NamedTuple):
    """What the compiled hooks read and write of the pedestrians' bodies, by name."""

    head_offset: np.ndarray  # (P,) m
    shin_extension: np.ndarray  # (P,) m
    geoms: np.ndarray  # (P, 16) geom ids: 15 bones, then the head
    mocap: np.ndarray  # (P,) mocap ids
    n_active: int  # the episode's pedestrians (the other slots are parked)
    geom_pos: np.ndarray  # model.geom_pos
    geom_quat: np.ndarray  # model.geom_quat
    mocap_pos: np.ndarray  # data.mocap_pos
    mocap_quat: np.ndarray  # data.mocap_quat
    park_depth: float  # m
    body_ids: np.ndarray  # (P,) body ids
    contype: np.ndarray  # (P,) compiled collision masks
    conaffinity: np.ndarray
    body_contype: np.ndarray  # model.body_contype (switched by culling)
    body_conaffinity: np.ndarray  # model.body_conaffinity
    contact_range_sq: float  # m^2: pedestrians nearer the robot than this stay in collision detection
    cull_far: bool  # whether the far ones leave it during a control step
    near: np.ndarray  # (P,) bool, written by cull_far: who is within the contact range
    geom_size: np.ndarray  # model.geom_size: capsule radius and half-length, the head's radius
    solid_rounds: int  # rounds of body_overlap_moves (0: bodies may pass through each other)
    roots: np.ndarray  # (P, 2) scratch of body_overlap_moves


@numba.njit(cache=True)
def pose_all(bodies, joints):
    """Pose the active pedestrians from ``joints`` (n_active, 16, 3); park the other slots. False, writing
    nothing, if a joint is not finite."""
    return _pose_kernel(joints, bodies.head_offset, bodies.shin_extension, bodies.geoms, bodies.mocap,
                        bodies.n_active, bodies.geom_pos, bodies.geom_quat, bodies.mocap_pos, bodies.mocap_quat,
                        bodies.park_depth)


@numba.njit(cache=True)
def pose_near(bodies, near, previous, final, frac, scratch):
    """The crowd's hook before each physics substep: pedestrians ``near`` (indices) posed with their
    joints a fraction ``frac`` of the way from ``previous`` to ``final``; ``scratch``: (16, 3)."""
    for i in range(near.size):
        p = near[i]
        for j in range(scratch.shape[0]):
            for c in range(3):
                scratch[j, c] = previous[p, j, c] + frac * (final[p, j, c] - previous[p, j, c])
        pose_person(p, scratch, bodies.head_offset, bodies.shin_extension, bodies.geoms, bodies.mocap,
                    bodies.geom_pos, bodies.geom_quat, bodies.mocap_pos, bodies.mocap_quat)


@numba.njit(cache=True)
def cull_far(bodies, joints, robot_x, robot_y):
    """Mark who is near the robot (``bodies.near``, from their roots in ``joints``); with ``cull_far``,
    take the others (and unused slots) out of MuJoCo's broadphase (collision masks 0). Returns whether
    anyone is near. A pedestrian beyond the contact range cannot touch the robot within a control step."""
    anyone = False
    n = bodies.n_active
    for i in range(bodies.body_ids.size):
        close = False
        if i < n:
            dx = joints[i, 0, 0] - robot_x
            dy = joints[i, 0, 1] - robot_y
            close = dx * dx + dy * dy < bodies.contact_range_sq
            anyone |= close
        bodies.near[i] = close
        keep = close or (i < n and not bodies.cull_far)
        bodies.body_contype[bodies.body_ids[i]] = bodies.contype[i] if keep else 0
        bodies.body_conaffinity[bodies.body_ids[i]] = bodies.conaffinity[i] if keep else 0
    return anyone


@numba.njit(cache=True)
def restore_masks(bodies):
    """Every pedestrian back in collision detection (after a control step's substeps)."""
    for i in range(bodies.body_ids.size):
        bodies.body_contype[bodies.body_ids[i]] = bodies.contype[i]
        bodies.body_conaffinity[bodies.body_ids[i]] = bodies.conaffinity[i]


@numba.njit(cache=True)
def _pose_kernel(joints, head_offset, shin_extension, geoms, mocap, n, geom_pos, geom_quat, mocap_pos, mocap_quat,
                 park_depth):
    """Write bodies and limb geoms for ``n`` active pedestrians; park the other slots.

    Returns False, writing nothing, if a joint is not finite.
    """
    for p in range(n):
        for j in range(joints.shape[1]):
            for k in range(3):
                if not np.isfinite(joints[p, j, k]):
                    return False
    for p in range(n):
        pose_person(p, joints[p], head_offset, shin_extension, geoms, mocap, geom_pos, geom_quat, mocap_pos,
                    mocap_quat)
    for p in range(n, mocap.size):
        mocap_pos[mocap[p], 0] = 0.0
        mocap_pos[mocap[p], 1] = 0.0
        mocap_pos[mocap[p], 2] = park_depth
        mocap_quat[mocap[p], 0] = 1.0
        mocap_quat[mocap[p], 1:] = 0.0
    return True


@numba.njit(cache=True)
def pose_person(p, joints, head_offset, shin_extension, geoms, mocap, geom_pos, geom_quat, mocap_pos, mocap_quat):
    """Write person ``p``'s body and limb geoms from their joints (16, 3).

    Each capsule sits at its bone's midpoint with its z-axis along the bone: the shortest rotation
    taking +z to the bone direction u, q = (1 + u_z, -u_y, u_x, 0) normalised (a half turn about x
    when u = -z). A shin's capsule is centred ``shin_extension / 2`` further along the bone, so that it
    reaches that far beyond the ankle. The head sphere sits beyond the head joint (the skull base)
    along the neck.
    Geom poses are local to the person's body, which stands on the floor under the root.
    """
    n_bones = _CHILD.size
    ox, oy = joints[0, 0], joints[0, 1]
    nux, nuy, nuz = 0.0, 0.0, 0.0
    for b in range(n_bones):
        pa, ch = _PARENT[b], _CHILD[b]
        ux = joints[ch, 0] - joints[pa, 0]
        uy = joints[ch, 1] - joints[pa, 1]
        uz = joints[ch, 2] - joints[pa, 2]
        length = max(np.sqrt(ux * ux + uy * uy + uz * uz), 1e-9)
        ux, uy, uz = ux / length, uy / length, uz / length
        g = geoms[p, b]
        shift = 0.5 * shin_extension[p] * SHIN_BONES[b]
        geom_pos[g, 0] = 0.5 * (joints[pa, 0] + joints[ch, 0]) + shift * ux - ox
        geom_pos[g, 1] = 0.5 * (joints[pa, 1] + joints[ch, 1]) + shift * uy - oy
        geom_pos[g, 2] = 0.5 * (joints[pa, 2] + joints[ch, 2]) + shift * uz
        w = 1.0 + uz
        if w < 1e-9:
            qw, qx, qy = 0.0, 1.0, 0.0
        else:
            qw, qx, qy = w, -uy, ux
        norm = np.sqrt(qw * qw + qx * qx + qy * qy)
        geom_quat[g, 0] = qw / norm
        geom_quat[g, 1] = qx / norm
        geom_quat[g, 2] = qy / norm
        geom_quat[g, 3] = 0.0
        if b == _NECK_BONE:
            nux, nuy, nuz = ux, uy, uz
    head = geoms[p, n_bones]
    geom_pos[head, 0] = joints[_HEAD, 0] + head_offset[p] * nux - ox
    geom_pos[head, 1] = joints[_HEAD, 1] + head_offset[p] * nuy - oy
    geom_pos[head, 2] = joints[_HEAD, 2] + head_offset[p] * nuz
    mocap_pos[mocap[p], 0] = ox
    mocap_pos[mocap[p], 1] = oy
    mocap_pos[mocap[p], 2] = 0.0
    mocap_quat[mocap[p], 0] = 1.0
    mocap_quat[mocap[p], 1:] = 0.0


BODY_GAP = 1e-3  # m: body_overlap_moves leaves two people this far apart where they touched
_PAIR_MARCHES = 12  # most moves of one pair in a round (each opens the deepest contact; rarely more than 3)
_MIN_OPENING = 0.25  # a contact opens at least this fast per metre of moving apart (see body_overlap_moves)


@numba.njit(cache=True)
def body_overlap_moves(bodies, moves):
    """Horizontal moves (``moves``, (n_active, 2), m) that take the posed bodies out of each other.

    The bodies are the capsules and head spheres as posed (``geom_pos``/``geom_quat`` local to each person's
    root, ``mocap_pos``). Two people who overlap move apart along the line of their roots, half each: by
    (o + ``BODY_GAP``) / g at a time, o the deepest overlap of one's capsule with the other's and g the
    share of that line in the direction between the two capsules' closest points (how fast moving apart opens
    that contact; at least ``_MIN_OPENING``, so that an arm caught behind another's is pulled through), until
    they are clear. Pairs are settled one after the other with the moves of earlier pairs applied
    (Gauss-Seidel, index order: deterministic), for ``bodies.solid_rounds`` rounds or until nobody overlaps.
    A pair moves at most ``_PAIR_MARCHES`` times a round. Returns the deepest overlap the last round found
    before its moves (m): 0 when the moves leave everyone clear (with rounds to spare). Posing is not changed:
    the caller moves the people (the crowd decides what its walls allow) and poses again.
    """
    n = bodies.n_active
    roots = bodies.roots
    geoms, size, gpos = bodies.geoms, bodies.geom_size, bodies.geom_pos
    k = geoms.shape[1]
    reach = np.zeros(n)
    for p in range(n):
        roots[p, 0] = bodies.mocap_pos[bodies.mocap[p], 0]
        roots[p, 1] = bodies.mocap_pos[bodies.mocap[p], 1]
        moves[p, 0] = 0.0
        moves[p, 1] = 0.0
        for a in range(k):
            g = geoms[p, a]
            half = size[g, 1] if a < k - 1 else 0.0
            reach[p] = max(reach[p], math.sqrt(gpos[g, 0] ** 2 + gpos[g, 1] ** 2) + half + size[g, 0])
    left = 0.0
    for _ in range(bodies.solid_rounds):
        left = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                rx, ry = roots[p, 0] - roots[q, 0], roots[p, 1] - roots[q, 1]
                r = math.sqrt(rx * rx + ry * ry)
                if r >= reach[p] + reach[q]:
                    continue
                ux, uy = (rx / r, ry / r) if r > 0 else (-1.0, 0.0)  # coincident roots: a fixed direction
                for _march in range(_PAIR_MARCHES):
                    deepest, nx, ny = _deepest_contact(bodies, roots, p, q)
                    if deepest <= 0.0:
                        break
                    left = max(left, deepest)
                    opening = max(nx * ux + ny * uy, _MIN_OPENING)
                    step = 0.5 * (deepest + BODY_GAP) / opening
                    roots[p, 0] += step * ux
                    roots[p, 1] += step * uy
                    roots[q, 0] -= step * ux
                    roots[q, 1] -= step * uy
                    moves[p, 0] += step * ux
                    moves[p, 1] += step * uy
                    moves[q, 0] -= step * ux
                    moves[q, 1] -= step * uy
        if left == 0.0:
            break
    return left


@numba.njit(cache=True)
def _deepest_contact(bodies, roots, p, q):
    """The deepest overlap (m) of a capsule of ``p`` with one of ``q`` at the ``roots`` (P, 2), and the
    horizontal part (x, y) of the unit vector from ``q``'s closest point to ``p``'s there."""
    geoms, size, gpos, gquat = bodies.geoms, bodies.geom_size, bodies.geom_pos, bodies.geom_quat
    k = geoms.shape[1]
    deepest, nx, ny = 0.0, 0.0, 0.0
    for a in range(k):
        ga = geoms[p, a]
        ha = size[ga, 1] if a < k - 1 else 0.0
        ax, ay, az = _capsule_axis(gquat, ga, ha)
        cx, cy, cz = gpos[ga, 0] + roots[p, 0], gpos[ga, 1] + roots[p, 1], gpos[ga, 2]
        pax, pay, paz = cx - ax, cy - ay, cz - az
        for b in range(k):
            gb = geoms[q, b]
            hb = size[gb, 1] if b < k - 1 else 0.0
            # Bounding spheres first: most capsule pairs of two people are far apart.
            ex, ey, ez = gpos[gb, 0] + roots[q, 0] - cx, gpos[gb, 1] + roots[q, 1] - cy, gpos[gb, 2] - cz
            bound = ha + size[ga, 0] + hb + size[gb, 0]
            if ex * ex + ey * ey + ez * ez >= bound * bound:
                continue
            bx, by, bz = _capsule_axis(gquat, gb, hb)
            dx, dy, dz = segment_gap(pax, pay, paz, 2 * ax, 2 * ay, 2 * az, gpos[gb, 0] + roots[q, 0] - bx,
                                     gpos[gb, 1] + roots[q, 1] - by, gpos[gb, 2] - bz, 2 * bx, 2 * by, 2 * bz)
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            o = size[ga, 0] + size[gb, 0] - d
            if o > deepest:
                deepest = o
                nx, ny = (dx / d, dy / d) if d > 0 else (0.0, 0.0)
    return deepest, nx, ny


@numba.njit(cache=True, inline="always")
def _capsule_axis(quat, g, half):
    """Half the axis of geom ``g`` (its local z-axis times ``half``), from the pose's quaternion (w, x, y, 0)."""
    w, x, y = quat[g, 0], quat[g, 1], quat[g, 2]
    return 2 * w * y * half, -2 * w * x * half, (1 - 2 * (x * x + y * y)) * half


def deepest_overlap(model: mujoco.MjModel, data: mujoco.MjData, bodies: PedestrianBodies) -> float:
    """Deepest penetration (m) between the capsules and head spheres of two different active pedestrians, from
    the geoms' world poses in ``data`` (call ``mj_forward`` after posing); 0 when nobody overlaps."""
    geoms = bodies.geoms[:bodies.active]
    size = model.geom_size[geoms]
    half = size[..., 1].copy()
    half[:, -1] = 0.0  # the head is a sphere
    return float(_deepest_overlap(data.geom_xpos[geoms], data.geom_xmat[geoms], size[..., 0].copy(), half))


@numba.njit(cache=True)
def _deepest_overlap(pos, mat, radius, half):
    worst = 0.0
    n, k = radius.shape
    for p in range(n):
        for q in range(p + 1, n):
            for a in range(k):
                ax, ay, az = mat[p, a, 2] * half[p, a], mat[p, a, 5] * half[p, a], mat[p, a, 8] * half[p, a]
                for b in range(k):
                    bx, by, bz = mat[q, b, 2] * half[q, b], mat[q, b, 5] * half[q, b], mat[q, b, 8] * half[q, b]
                    d = math.sqrt(segment_distance2(pos[p, a, 0] - ax, pos[p, a, 1] - ay, pos[p, a, 2] - az,
                                                2 * ax, 2 * ay, 2 * az, pos[q, b, 0] - bx, pos[q, b, 1] - by,
                                                pos[q, b, 2] - bz, 2 * bx, 2 * by, 2 * bz))
                    worst = max(worst, radius[p, a] + radius[q, b] - d)
    return worst
