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

import mujoco
import numpy as np

from proxemo_sim.gait.skeleton import BONES, JOINT_INDEX, BodyShape
from proxemo_sim.sim.arena import N_BONES, PEDESTRIAN_PREFIX

_PARENT = np.array([p for p, _ in BONES])
_CHILD = np.array([c for _, c in BONES])
_HEAD = JOINT_INDEX["head"]
_NECK_BONE = [c for _, c in BONES].index(_HEAD)  # the bone that ends at the head joint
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
        self._head_offset = np.zeros(p)  # m beyond the head joint (skull base) along neck -> head
        # Scratch buffers for pose(), sized for the capacity.
        self._pos = np.zeros((p, N_BONES + 1, 3))
        self._quat = np.zeros((p, N_BONES + 1, 4))
        self._quat[..., 0] = 1.0

    def geom_owner(self) -> dict[int, int]:
        """Map geom id -> pedestrian index, for contact and sensor classification."""
        return {int(g): i for i in range(self.capacity) for g in self.geoms[i]}

    def set_bodies(self, bodies: list[BodyShape]) -> None:
        """Give the first ``len(bodies)`` slots these people's sizes; park the rest."""
        if len(bodies) > self.capacity:
            raise ValueError(f"{len(bodies)} pedestrians requested but the scene has room for {self.capacity}")
        m = self.model
        for i, body in enumerate(bodies):
            half = 0.5 * body.bone_lengths()
            radii = body.limb_radii()
            bone_geoms = self.geoms[i, :N_BONES]
            # A capsule's half-length excludes its round ends: shorten by the radius so limbs meet
            # at the joints instead of overlapping past them, but never below zero.
            m.geom_size[bone_geoms, 0] = radii
            m.geom_size[bone_geoms, 1] = np.maximum(half - radii, 0.0)
            m.geom_rbound[bone_geoms] = m.geom_size[bone_geoms, 1] + radii
            head = self.geoms[i, N_BONES]
            m.geom_size[head, 0] = body.head_radius
            m.geom_rbound[head] = body.head_radius
            self._head_offset[i] = body.head_center_offset
        self.active = len(bodies)

    def pose(self, data: mujoco.MjData, joints: np.ndarray) -> None:
        """Place the active pedestrians' bodies from joints (active, 16, 3) and park the others."""
        n = self.active
        if joints.shape != (n, 16, 3):
            raise ValueError(f"expected joints of shape ({n}, 16, 3), got {joints.shape}")
        if not np.all(np.isfinite(joints)):
            raise ValueError("pedestrian joints contain NaN or inf")
        pos, quat = self._pos[:n], self._quat[:n]
        a, b = joints[:, _PARENT], joints[:, _CHILD]
        pos[:, :N_BONES] = 0.5 * (a + b)
        axis = b - a
        length = np.linalg.norm(axis, axis=-1, keepdims=True)
        u = axis / np.maximum(length, 1e-9)
        # The head joint is the skull base; the sphere's centre lies beyond it along the neck.
        pos[:, N_BONES] = joints[:, _HEAD] + self._head_offset[:n, None] * u[:, _NECK_BONE]
        # Shortest rotation taking +z to u: q = (1 + u_z, -u_y, u_x, 0), normalised; u = -z is
        # handled by a half turn about x.
        w = 1.0 + u[..., 2]
        q = quat[:, :N_BONES]
        q[..., 0] = w
        q[..., 1] = -u[..., 1]
        q[..., 2] = u[..., 0]
        q[..., 3] = 0.0
        flip = w < 1e-9
        q[flip] = (0.0, 1.0, 0.0, 0.0)
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        # The body sits on the floor under the root; the geoms' local poses are world minus that.
        origin = np.zeros((n, 3))
        origin[:, :2] = joints[:, 0, :2]
        pos -= origin[:, None, :]
        m = self.model
        m.geom_pos[self.geoms[:n]] = pos
        m.geom_quat[self.geoms[:n]] = quat[:n]
        data.mocap_pos[self.mocap[:n]] = origin
        data.mocap_quat[self.mocap[:n]] = (1.0, 0.0, 0.0, 0.0)
        if n < self.capacity:
            park = self.mocap[n:]
            data.mocap_pos[park] = (0.0, 0.0, PARK_DEPTH)
            data.mocap_quat[park] = (1.0, 0.0, 0.0, 0.0)
