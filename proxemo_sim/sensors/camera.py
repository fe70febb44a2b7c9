"""A skeleton camera on the Jackal's mast: what a RealSense D435 plus a 3D pose tracker would report.

Each frame, every pedestrian's 16 joints are expressed in the camera frame of
:mod:`proxemo_sim.gait.views` (x right, y up, z forward) and kept only where the tracker could see
them:

* **field of view**: the joint projects inside the 640 x 480 image of a pinhole camera with the
  configured horizontal and vertical fields of view;
* **working range**: its depth (z along the optical axis, what a depth camera measures) lies in
  ``[min_range, max_range]``;
* **occlusion**: the straight line from the camera to the joint meets no wall or obstacle and no
  other pedestrian's limb. All joints of all pedestrians are tested in one numba-compiled pass;
  other pedestrians are the scene's capsules (radius and length from the model) laid along the
  bones between their joints of this frame, and the head sphere, as
  :class:`~proxemo_sim.sim.pedestrians.PedestrianBodies` places them, so the occluders match the
  frame even when the MuJoCo bodies are posed less often than the camera runs.
  **Simplification**: a pedestrian's own limbs never hide its own joints (the far
  arm behind the torso stays visible). 2D keypoint detectors report such self-occluded joints
  anyway, guessed from the body's shape, so this is closer to a pose tracker than to a ray model;
* **random misses**: each visible joint is dropped with probability ``joint_dropout``.

Missing joints are NaN. A pedestrian counts as detected when at least ``min_joints`` joints
survive. Measured joints carry noise that grows with depth (see :class:`CameraConfig`): pixel
noise on the keypoint in the image (lateral error proportional to depth) and the D435's stereo
depth error (proportional to depth squared).

The robot's own body is not an occluder: the camera sits on the mast 1.0 m above the ground, and
a ray to an ankle clears the 0.25 m chassis top unless the ankle is closer than about 0.35 m,
inside ``min_range``.

RGB frames (off by default) are rendered by ``mujoco.Renderer`` from the model's camera
"robot_camera" (EGL; :mod:`proxemo_sim` sets ``MUJOCO_GL=egl``). MuJoCo cameras have square
pixels and the model's vertical field of view (42 deg), so at 640 x 480 the rendered image spans
about 54 deg horizontally, narrower than the skeleton camera's 69.4 deg; the rendered pedestrians are
the MuJoCo bodies as last posed, which may lag the joints of the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numba
import numpy as np

from proxemo_sim.gait.skeleton import BONES, JOINT_INDEX, N_JOINTS
from proxemo_sim.sensors.raycast import BOX, CAPSULE, CYLINDER, SPHERE, ray_geom
from proxemo_sim.sim.arena import GROUP_ARENA, OBSTACLE_PREFIX, WALL_PREFIX
from proxemo_sim.sim.geometry import segment_distance2
from proxemo_sim.sim.pedestrians import SHIN_BONES, PedestrianBodies

_PARENT = np.array([p for p, _ in BONES], dtype=np.int64)
_CHILD = np.array([c for _, c in BONES], dtype=np.int64)
_HEAD = JOINT_INDEX["head"]
_NECK = JOINT_INDEX["neck"]
_HIPS = (JOINT_INDEX["root"], JOINT_INDEX["l_hip"], JOINT_INDEX["r_hip"])


@dataclass(frozen=True)
class CameraConfig:
    """The skeleton camera's figures and where they come from.

    Image and rate: Intel RealSense D435 colour stream as ProxEmo used it (REFERENCE section 6):
    640 x 480 at 30 fps, colour field of view 69.4 x 42.5 deg (D400 datasheet, Intel doc. 337029).

    Working range: ``min_range`` 0.5 m because closer than that a standing adult overflows the
    42.5 deg vertical field (at 0.5 m the image spans only 0.39 m vertically) and the D435's depth
    stops near 0.3 m (its minimum depth at 848 x 480); ``max_range`` 8 m because there a 1.7 m person
    is about 130 px tall, near the small end that 2D pose detectors handle, and the depth error
    below has grown to about 0.23 m per joint, larger than a limb's width.

    Depth noise: Intel's formula for the D400 stereo RMS depth error (Grunnet-Jepsen, Sweetser,
    Woodfill, "Tuning depth cameras for best performance", Intel white paper, 2019, section 2)
    ``sigma_z = z^2 * subpixel / (focal_px * baseline)`` with ``focal_px = 0.5 * x_res / tan(HFOV / 2)``.
    D435: baseline 50 mm, depth HFOV 87 deg at 848 px (focal about 447 px), subpixel RMS 0.08 (the
    white paper's typical figure for a textured scene). That gives 3.6 mm at 1 m, 14 mm at 2 m,
    57 mm at 4 m, 0.23 m at 8 m. ``depth_noise_floor`` (assumed, 2 cm) stands for the rest: a joint
    centre lies inside the limb, a few cm behind the surface the depth pixel sees. The two add in
    quadrature.

    Keypoint noise: ``pixel_noise`` 2 px standard deviation on each image coordinate and
    ``joint_dropout`` 2% random misses per joint and frame are assumed figures of a 2D keypoint
    detector on clear views (not from a cited measurement); a pixel error turns into a lateral error
    of ``z * pixel_noise / focal`` in metres, so it grows linearly with depth.
    """

    width: int = 640  # px
    height: int = 480  # px
    hfov_deg: float = 69.4  # horizontal field of view
    vfov_deg: float = 42.5  # vertical field of view
    rate_hz: float = 30.0  # frames per second
    min_range: float = 0.5  # m, nearest joint depth the tracker reports
    max_range: float = 8.0  # m, farthest joint depth the tracker reports
    pixel_noise: float = 2.0  # px, std of each image coordinate of a keypoint
    stereo_baseline: float = 0.050  # m, D435 left-right imager distance
    depth_hfov_deg: float = 87.0  # deg, D435 depth field of view (horizontal)
    depth_width: int = 848  # px, depth resolution Intel recommends for the D435
    subpixel_rms: float = 0.08  # disparity RMS error in pixels
    depth_noise_floor: float = 0.02  # m, depth error that does not shrink with distance (assumed)
    joint_dropout: float = 0.02  # chance that a visible joint is missed in a frame
    min_joints: int = 8  # joints needed for a detection
    occlusion: bool = True  # walls, obstacles and other people hide joints (False: for ablations only)
    view_limits: bool = True  # the image's borders and the working range cut joints (False: ablations only)
    render_rgb: bool = False  # also render an RGB image each frame (EGL)

    def __post_init__(self) -> None:
        for name in ("width", "height", "depth_width", "min_joints"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"CameraConfig.{name} must be a positive integer, got {value!r}")
        if self.min_joints > N_JOINTS:
            raise ValueError(f"CameraConfig.min_joints must be at most {N_JOINTS}, got {self.min_joints}")
        for name in ("hfov_deg", "vfov_deg", "depth_hfov_deg"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0 < value < 180):
                raise ValueError(f"CameraConfig.{name} must be in (0, 180) degrees, got {value!r}")
        for name in ("rate_hz", "stereo_baseline"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"CameraConfig.{name} must be a positive finite number, got {value!r}")
        for name in ("pixel_noise", "subpixel_rms", "depth_noise_floor"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"CameraConfig.{name} must be a finite number >= 0, got {value!r}")
        if not (0 <= self.joint_dropout <= 1):
            raise ValueError(f"CameraConfig.joint_dropout must be in [0, 1], got {self.joint_dropout!r}")
        if not (0 <= self.min_range < self.max_range) or not np.isfinite(self.max_range):
            raise ValueError("CameraConfig needs 0 <= min_range < max_range < inf, got "
                             f"min_range={self.min_range!r}, max_range={self.max_range!r}")

    @property
    def focal_px(self) -> tuple[float, float]:
        """(fx, fy) in pixels of the colour image."""
        return (0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2),
                0.5 * self.height / math.tan(math.radians(self.vfov_deg) / 2))

    @property
    def depth_focal_px(self) -> float:
        return 0.5 * self.depth_width / math.tan(math.radians(self.depth_hfov_deg) / 2)

    def depth_std(self, z: np.ndarray | float) -> np.ndarray:
        """Standard deviation (m) of a joint's measured depth at depth ``z`` (m)."""
        z = np.asarray(z, dtype=float)
        stereo = z * z * self.subpixel_rms / (self.depth_focal_px * self.stereo_baseline)
        return np.sqrt(stereo * stereo + self.depth_noise_floor ** 2)


@dataclass
class CameraFrame:
    """One frame of detections. Row i of every array is one detected pedestrian."""

    time: float  # s, simulation time of the frame
    index: np.ndarray  # (D,) true pedestrian index of each detection (tracker bookkeeping only)
    joints: np.ndarray  # (D, 16, 3) camera frame (x right, y up, z forward), NaN where missing
    visible: np.ndarray  # (D, 16) bool
    position: np.ndarray  # (3,) camera position in the world
    yaw: float  # rad, heading of the optical axis in the world
    rotation: np.ndarray  # (3, 3) world -> camera: camera = rotation @ (world - position)
    base_pose: np.ndarray  # (3,) x, y, yaw of the robot base in the world at this frame
    rgb: np.ndarray | None = field(default=None)  # (H, W, 3) uint8 when rendering is on

    @property
    def pose(self) -> tuple[np.ndarray, float]:
        return self.position, self.yaw

    def to_world(self, points_cam: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points -> world points."""
        return self.position + np.asarray(points_cam) @ self.rotation

    def to_robot_xy(self, points_cam: np.ndarray) -> np.ndarray:
        """(..., 3) camera-frame points -> (..., 2) points in the robot frame (x forward, y left)."""
        return world_to_robot_xy(self.to_world(points_cam)[..., :2], self.base_pose)

    def centres(self) -> np.ndarray:
        """(D, 3) camera-frame centre of each detection: mean of the visible root and hips, else of
        all visible joints (a detection always has some)."""
        return detection_centres(self.joints)


def detection_centres(joints_cam: np.ndarray) -> np.ndarray:
    """(D, 16, 3) joints with NaN for missing -> (D, 3): mean of the visible root and hips, or of
    all visible joints where none of those is visible (NaN where no joint is)."""
    joints_cam = np.ascontiguousarray(joints_cam, dtype=np.float64)
    centre = np.empty((len(joints_cam), 3))
    _detection_centres(joints_cam, _HIPS_ARRAY, centre)
    return centre


_HIPS_ARRAY = np.array(_HIPS)


@numba.njit(cache=True)
def _detection_centres(joints, hips, centre):
    """centre[d] = the mean of detection d's root and hips whose x is finite, or else of every finite joint
    coordinate. The sums run in the order numpy's masked sum and ``nanmean`` add, from +0.0 (tested to the bit),
    a missing value counted as 0.0."""
    for d in range(joints.shape[0]):
        n = 0
        sx = sy = sz = 0.0
        for k in range(hips.size):
            h = hips[k]
            ok = math.isfinite(joints[d, h, 0])
            vx = joints[d, h, 0] if ok else 0.0
            vy = joints[d, h, 1] if ok else 0.0
            vz = joints[d, h, 2] if ok else 0.0
            sx, sy, sz = sx + vx, sy + vy, sz + vz  # from +0.0, as numpy's sum (so -0.0 terms give +0.0)
            n += ok
        if n > 0:
            centre[d, 0], centre[d, 1], centre[d, 2] = sx / n, sy / n, sz / n
        else:
            centre[d] = nanmean_rows(joints[d])


@numba.njit(cache=True)
def nanmean_rows(points):
    """``np.nanmean(points, axis=0)`` of a 2-D array, summed in numpy's order from +0.0 (the same bits; NaN in a
    column with no number)."""
    out = np.empty(points.shape[1])
    for c in range(points.shape[1]):
        total = 0.0
        count = 0
        for i in range(points.shape[0]):
            v = points[i, c]
            if math.isnan(v):
                v = 0.0
            else:
                count += 1
            total = total + v
        out[c] = total / count if count else np.nan
    return out


def world_to_robot_xy(points_xy: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
    """(..., 2) world points -> the robot frame of ``base_pose`` (x, y, yaw)."""
    c, s = math.cos(base_pose[2]), math.sin(base_pose[2])
    points = np.asarray(points_xy, dtype=np.float64)
    if points.ndim == 2 and points.shape[1] == 2:  # the common case, compiled: the same operations, so the same bits
        return _to_robot_xy(np.ascontiguousarray(points), float(base_pose[0]), float(base_pose[1]), c, s)
    rel = points - base_pose[:2]
    return np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], axis=-1)


@numba.njit(cache=True)
def _to_robot_xy(points, bx, by, c, s):
    out = np.empty_like(points)
    for i in range(points.shape[0]):
        rx, ry = points[i, 0] - bx, points[i, 1] - by
        out[i, 0] = c * rx + s * ry
        out[i, 1] = -s * rx + c * ry
    return out


# ---------------------------------------------------------------------------------------------
# The visibility pass
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _visibility(joints, origin, rot, fx, fy, cx, cy, width, height, zmin, zmax, geom_size, geoms, head_offset,
                shin_extension, shin_bones, parent, child, head, neck,
                a_pos, a_mat, a_size, a_type, a_rbound, occlude, cam, visible):
    """Camera-frame joints and their visibility (FOV, range, occlusion) for all pedestrians at once.

    ``joints`` (N, 16, 3) world; ``rot`` rows are the camera axes in the world; ``geom_size`` the model's
    geom sizes and ``geoms`` (>= N, 16) each person's geoms (15 bones, then the head): column 0 the limb
    radius, column 1 the capsule's segment half-length; ``head_offset`` (>= N,) how far the head sphere's
    centre lies beyond the head joint; a bone's capsule reaches ``shin_extension[p] * shin_bones[b]`` beyond
    its child joint (the shins of whole bodies);
    ``a_*`` the arena's blocking geoms; ``occlude`` False skips the occlusion test.
    Writes ``cam`` (N, 16, 3) and ``visible`` (N, 16).
    """
    n = joints.shape[0]
    nj = joints.shape[1]
    nb = parent.size
    ox, oy, oz = origin[0], origin[1], origin[2]
    # Bounding vertical cylinder of each body (horizontal centre, radius, height span): cheap to test
    # a ray against, and much tighter around an upright person than a sphere.
    centre = np.zeros((n, 2))
    bound = np.zeros(n)
    zlo = np.full(n, np.inf)
    zhi = np.full(n, -np.inf)
    for p in range(n):
        for j in range(nj):
            dx, dy, dz = joints[p, j, 0] - ox, joints[p, j, 1] - oy, joints[p, j, 2] - oz
            x = rot[0, 0] * dx + rot[0, 1] * dy + rot[0, 2] * dz
            y = rot[1, 0] * dx + rot[1, 1] * dy + rot[1, 2] * dz
            z = rot[2, 0] * dx + rot[2, 1] * dy + rot[2, 2] * dz
            cam[p, j, 0], cam[p, j, 1], cam[p, j, 2] = x, y, z
            ok = zmin <= z <= zmax and z > 0.0
            if ok:
                u = cx + fx * x / z
                v = cy - fy * y / z
                ok = 0.0 <= u < width and 0.0 <= v < height
            visible[p, j] = ok
            centre[p, 0] += joints[p, j, 0] / nj
            centre[p, 1] += joints[p, j, 1] / nj
            zlo[p] = min(zlo[p], joints[p, j, 2])
            zhi[p] = max(zhi[p], joints[p, j, 2])
        rmax = 0.0
        for j in range(nj):
            ex = joints[p, j, 0] - centre[p, 0]
            ey = joints[p, j, 1] - centre[p, 1]
            rmax = max(rmax, ex * ex + ey * ey)
        rr = 0.0
        for b in range(geoms.shape[1]):
            rr = max(rr, geom_size[geoms[p, b], 0])
        bound[p] = math.sqrt(rmax) + rr
        zlo[p] -= rr
        zhi[p] += rr
    # Each body's capsules (the scene's: centred between the joints along the bone, with the segment
    # half-length the scene gives it, the bone minus its round ends) and head sphere, once per frame.
    seg_start = np.empty((n, nb, 3))
    seg_dir = np.empty((n, nb, 3))
    head_rel = np.empty((n, 3))  # the head sphere's centre, from the camera
    if occlude:
        for q in range(n):
            for b in range(nb):
                a0, a1 = parent[b], child[b]
                vx = joints[q, a1, 0] - joints[q, a0, 0]
                vy = joints[q, a1, 1] - joints[q, a0, 1]
                vz = joints[q, a1, 2] - joints[q, a0, 2]
                bone = math.sqrt(vx * vx + vy * vy + vz * vz)
                scale = geom_size[geoms[q, b], 1] / bone if bone > 1e-9 else 0.0
                shift = 0.5 * (shin_extension[q] * shin_bones[b]) / bone if bone > 1e-9 else 0.0
                seg_start[q, b, 0] = 0.5 * (joints[q, a0, 0] + joints[q, a1, 0]) + (shift - scale) * vx
                seg_start[q, b, 1] = 0.5 * (joints[q, a0, 1] + joints[q, a1, 1]) + (shift - scale) * vy
                seg_start[q, b, 2] = 0.5 * (joints[q, a0, 2] + joints[q, a1, 2]) + (shift - scale) * vz
                seg_dir[q, b, 0], seg_dir[q, b, 1], seg_dir[q, b, 2] = 2 * scale * vx, 2 * scale * vy, 2 * scale * vz
            # The head sphere sits ``head_offset`` beyond the head joint along the neck.
            nx = joints[q, head, 0] - joints[q, neck, 0]
            ny = joints[q, head, 1] - joints[q, neck, 1]
            nz = joints[q, head, 2] - joints[q, neck, 2]
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
            k = head_offset[q] / nn if nn > 1e-9 else 0.0
            head_rel[q, 0] = joints[q, head, 0] + k * nx - ox
            head_rel[q, 1] = joints[q, head, 1] + k * ny - oy
            head_rel[q, 2] = joints[q, head, 2] + k * nz - oz
    for p in range(n):
        for j in range(nj):
            if not visible[p, j] or not occlude:
                continue
            ux, uy, uz = joints[p, j, 0] - ox, joints[p, j, 1] - oy, joints[p, j, 2] - oz
            length = math.sqrt(ux * ux + uy * uy + uz * uz)
            blocked = False
            # Other pedestrians: cull by the bounding cylinder, then each bone capsule and the head.
            hor = ux * ux + uy * uy
            for q in range(n):
                if q == p:
                    continue
                wx, wy = centre[q, 0] - ox, centre[q, 1] - oy
                s = min(max((wx * ux + wy * uy) / hor, 0.0), 1.0) if hor > 1e-12 else 0.0
                ex, ey = wx - s * ux, wy - s * uy
                if ex * ex + ey * ey > bound[q] * bound[q]:
                    continue
                if max(oz, oz + uz) < zlo[q] or min(oz, oz + uz) > zhi[q]:
                    continue
                for b in range(nb):
                    r = geom_size[geoms[q, b], 0]
                    d2 = segment_distance2(ox, oy, oz, ux, uy, uz, seg_start[q, b, 0], seg_start[q, b, 1],
                                            seg_start[q, b, 2], seg_dir[q, b, 0], seg_dir[q, b, 1], seg_dir[q, b, 2])
                    if d2 < r * r:
                        blocked = True
                        break
                if not blocked:
                    hx, hy, hz = head_rel[q, 0], head_rel[q, 1], head_rel[q, 2]
                    s = min(max((hx * ux + hy * uy + hz * uz) / (length * length), 0.0), 1.0)
                    ex, ey, ez = hx - s * ux, hy - s * uy, hz - s * uz
                    r = geom_size[geoms[q, nb], 0]
                    blocked = ex * ex + ey * ey + ez * ez < r * r
                if blocked:
                    break
            if blocked:
                visible[p, j] = False
                continue
            # Walls and obstacles: entry distance of the ray, in each geom's frame.
            dx, dy, dz = ux / length, uy / length, uz / length
            for g in range(a_type.size):
                wx, wy, wz = a_pos[g, 0] - ox, a_pos[g, 1] - oy, a_pos[g, 2] - oz
                s = min(max(wx * dx + wy * dy + wz * dz, 0.0), length)
                ex, ey, ez = wx - s * dx, wy - s * dy, wz - s * dz
                if ex * ex + ey * ey + ez * ez > a_rbound[g] * a_rbound[g]:
                    continue
                R = a_mat[g]
                # Ray origin and direction in the geom frame: R^T (o - c), R^T d.
                lx = -(wx * R[0] + wy * R[3] + wz * R[6])
                ly = -(wx * R[1] + wy * R[4] + wz * R[7])
                lz = -(wx * R[2] + wy * R[5] + wz * R[8])
                ldx = dx * R[0] + dy * R[3] + dz * R[6]
                ldy = dx * R[1] + dy * R[4] + dz * R[7]
                ldz = dx * R[2] + dy * R[5] + dz * R[8]
                t = ray_geom(a_type[g], lx, ly, lz, ldx, ldy, ldz, a_size[g, 0], a_size[g, 1], a_size[g, 2])
                if t < length:
                    visible[p, j] = False
                    break


_NO_DRAWS = np.zeros((0, N_JOINTS, 3))


@numba.njit(cache=True)
def _visibility_frames(frames, origin, rot, fx, fy, cx, cy, width, height, zmin, zmax, geom_size, geoms, head_offset,
                       shin_extension, shin_bones, parent, child, head, neck, a_pos, a_mat, a_size, a_type, a_rbound,
                       occlude, cam, visible):
    """:func:`_visibility` of each frame of (F, N, 16, 3) world joints, into (F, N, 16, 3) and (F, N, 16)."""
    for f in range(frames.shape[0]):
        _visibility(frames[f], origin, rot, fx, fy, cx, cy, width, height, zmin, zmax, geom_size, geoms, head_offset,
                    shin_extension, shin_bones, parent, child, head, neck, a_pos, a_mat, a_size, a_type, a_rbound,
                    occlude, cam[f], visible[f])


@numba.njit(cache=True)
def _detected(visible, min_joints):
    """Rows of ``visible`` (D, 16) with at least ``min_joints`` visible joints, ascending."""
    out = np.empty(visible.shape[0], dtype=np.int64)
    n = 0
    for d in range(visible.shape[0]):
        count = 0
        for j in range(visible.shape[1]):
            count += visible[d, j]
        if count >= min_joints:
            out[n] = d
            n += 1
    return out[:n]


@numba.njit(cache=True)
def _all_finite(x):
    for v in x.ravel():
        if not math.isfinite(v):
            return False
    return True


@numba.njit(cache=True)
def _measure(cam, visible, draw, fx, fy, pixel_noise, stereo_k, floor):
    """In place: add keypoint and depth noise (``draw`` standard normals, or empty for none) to the
    visible joints and set the others to NaN.

    The image coordinate x / z moves by ``pixel_noise / f`` per unit draw; the depth by
    ``sqrt((stereo_k z^2)^2 + floor^2)`` (:meth:`CameraConfig.depth_std`); the point is then
    back-projected at the noisy depth.
    """
    noisy = draw.shape[0] > 0
    for d in range(cam.shape[0]):
        for j in range(cam.shape[1]):
            if not visible[d, j]:
                cam[d, j, 0] = np.nan
                cam[d, j, 1] = np.nan
                cam[d, j, 2] = np.nan
            elif noisy:
                z = cam[d, j, 2]
                stereo = stereo_k * z * z
                zn = max(z + math.sqrt(stereo * stereo + floor * floor) * draw[d, j, 2], 1e-3)
                cam[d, j, 0] = (cam[d, j, 0] / z + draw[d, j, 0] * pixel_noise / fx) * zn
                cam[d, j, 1] = (cam[d, j, 1] / z + draw[d, j, 1] * pixel_noise / fy) * zn
                cam[d, j, 2] = zn


# ---------------------------------------------------------------------------------------------
class SkeletonCamera:
    """The skeleton camera of one compiled scene; every look-up by name happens here, once."""

    def __init__(self, model: mujoco.MjModel, camera: int | str = "robot_camera",
                 config: CameraConfig | None = None, base_body: int | str | None = None,
                 bodies: PedestrianBodies | None = None):
        """``camera``: the MuJoCo camera (id or name) whose pose the skeleton camera takes; ``base_body``:
        the body whose frame is the robot frame (default: the root body of the camera's body tree);
        ``bodies``: the world's pedestrian bodies (for the head sphere's offset from the head joint,
        which is set per person; without them the sphere is centred on the joint)."""
        self.model = model
        self.config = config or CameraConfig()
        if isinstance(camera, str):
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if cam_id < 0:
                raise ValueError(f"the model has no camera named {camera!r} for the skeleton camera")
            camera = cam_id
        if not (0 <= int(camera) < model.ncam):
            raise ValueError(f"camera id {camera!r} is not in the model (it has {model.ncam} cameras)")
        self.camera = int(camera)
        if base_body is None:
            base_body = int(model.body_rootid[model.cam_bodyid[self.camera]])
        elif isinstance(base_body, str):
            body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base_body)
            if body_id < 0:
                raise ValueError(f"the model has no body named {base_body!r} for the robot frame")
            base_body = body_id
        self.base_body = int(base_body)
        cfg = self.config
        self.fx, self.fy = cfg.focal_px
        self.cx, self.cy = cfg.width / 2, cfg.height / 2
        self._stereo_k = cfg.subpixel_rms / (cfg.depth_focal_px * cfg.stereo_baseline)  # sigma_z / z^2, 1/m
        self.bodies = bodies if bodies is not None else PedestrianBodies(model)
        self.pedestrian_geoms = self.bodies.geoms  # (P, 16): 15 bones then the head

        # Blocking arena geoms: visible walls and obstacles of the arena group (the floor cannot lie
        # between a camera above it and a joint above it).
        keep, types = [], []
        for g in range(model.ngeom):
            if model.geom_group[g] != GROUP_ARENA or model.geom_rgba[g, 3] <= 0:
                continue
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if not (name.startswith(WALL_PREFIX) or name.startswith(OBSTACLE_PREFIX)):
                continue
            gtype = int(model.geom_type[g])
            if gtype not in (BOX, CYLINDER, CAPSULE, SPHERE):
                raise ValueError(f"camera: geom {name!r} has type {mujoco.mjtGeom(gtype).name}, which the "
                                 "occlusion test cannot intersect; use box, cylinder, capsule or sphere")
            keep.append(g)
            types.append(gtype)
        self.arena_geoms = np.array(keep, dtype=np.int64)
        self._arena_type = np.array(types, dtype=np.int64)
        self._arena_size = np.ascontiguousarray(model.geom_size[self.arena_geoms])
        self._arena_rbound = np.ascontiguousarray(model.geom_rbound[self.arena_geoms])
        # Arena geoms on the world body never move: their world poses come from the model, once.
        self._arena_static = bool(np.all(model.geom_bodyid[self.arena_geoms] == 0))
        self._arena_pos = np.ascontiguousarray(model.geom_pos[self.arena_geoms], dtype=np.float64)
        self._arena_mat = np.zeros((len(keep), 9))
        for row, g in enumerate(keep):
            mujoco.mju_quat2Mat(self._arena_mat[row], model.geom_quat[g])
        self._renderer: mujoco.Renderer | None = None
        self._views: tuple | None = None  # (data, cam_xpos, cam_xmat, xpos, xmat) views of the last data
        self._pose_cache: tuple | None = None  # (the poses' bytes, pose()'s result)

    # -----------------------------------------------------------------------------------------
    def pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(camera position (3,), world -> camera rotation (3, 3), robot base pose (x, y, yaw))."""
        views = self._views
        if views is None or views[0] is not data:
            # The binding builds a new array on every attribute access; keep the views of this data.
            views = self._views = (data, data.cam_xpos[self.camera], data.cam_xmat[self.camera],
                                   data.xpos[self.base_body], data.xmat[self.base_body])
        _, cam_pos, cam_mat, base_pos, base_mat = views
        # The camera's frames of one control step share one pose: reuse it while the poses' values are the same
        # (read-only arrays, since frames share them).
        key = cam_pos.tobytes() + cam_mat.tobytes() + base_pos.tobytes() + base_mat.tobytes()
        if self._pose_cache is not None and self._pose_cache[0] == key:
            return self._pose_cache[1]
        position = cam_pos.copy()
        # MuJoCo cameras look along their -z with +y up; the gait camera frame looks along +z.
        rotation = cam_mat.reshape(3, 3).T.copy()
        rotation[2] *= -1.0
        base_pose = np.array([base_pos[0], base_pos[1], math.atan2(base_mat[3], base_mat[0])])
        for array in (position, rotation, base_pose):
            array.flags.writeable = False
        self._pose_cache = (key, (position, rotation, base_pose))
        return position, rotation, base_pose

    def visibility(self, data: mujoco.MjData, joints_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free camera-frame joints (N, 16, 3) and which of them the camera sees (N, 16)."""
        joints = np.ascontiguousarray(joints_world, dtype=np.float64)
        n = self._check_joints(joints)
        position, rotation, _ = self.pose(data)
        return self._visibility(data, joints, n, position, rotation)

    def _visibility(self, data, joints, n, position, rotation) -> tuple[np.ndarray, np.ndarray]:
        cam, visible = self._visibility_of(data, joints[None], n, position, rotation)
        return cam[0], visible[0]

    def _visibility_of(self, data, frames, n, position, rotation) -> tuple[np.ndarray, np.ndarray]:
        """The compiled visibility pass over (F, N, 16, 3) checked world joints."""
        cfg = self.config
        cam = np.empty((len(frames), n, N_JOINTS, 3))
        visible = np.empty((len(frames), n, N_JOINTS), dtype=np.bool_)
        if cfg.view_limits:
            width, height, zmin, zmax = float(cfg.width), float(cfg.height), cfg.min_range, cfg.max_range
        else:  # any joint in front of the camera, whatever its pixel or depth (the intrinsics stay)
            width = height = zmax = math.inf
            zmin = 0.0
        _visibility_frames(frames, position, rotation, self.fx, self.fy, self.cx, self.cy, width,
                           height, zmin, zmax, self.model.geom_size, self.pedestrian_geoms, self._head_offset(n),
                           self.bodies.shin_extension, SHIN_BONES, _PARENT, _CHILD, _HEAD, _NECK,
                           *self._arena_pose(data), self._arena_size, self._arena_type, self._arena_rbound,
                           bool(cfg.occlusion), cam, visible)
        return cam, visible

    def _head_offset(self, n: int) -> np.ndarray:
        offset = getattr(self.bodies, "head_offset", None)  # set per person by PedestrianBodies.set_bodies
        return np.zeros(n) if offset is None else offset[:n]

    def _arena_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        if self._arena_static:
            return self._arena_pos, self._arena_mat
        return data.geom_xpos[self.arena_geoms], data.geom_xmat[self.arena_geoms]

    def visibility_frames(self, data: mujoco.MjData, joint_frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`visibility` of several frames of world joints (F, N, 16, 3) seen from one camera pose (a
        control step's frames): (F, N, 16, 3) noise-free camera-frame joints and (F, N, 16) visibility, in one
        compiled call. Deterministic: :meth:`observe` takes one frame's part (``seen``) and draws the rest."""
        frames = np.ascontiguousarray(joint_frames, dtype=np.float64)
        if frames.ndim != 4:
            raise ValueError(f"expected frames of pedestrian joints (F, N, {N_JOINTS}, 3), got {frames.shape}")
        for frame in frames:
            self._check_joints(frame)
        position, rotation, _ = self.pose(data)
        return self._visibility_of(data, frames, frames.shape[1], position, rotation)

    def observe(self, data: mujoco.MjData, joints_world: np.ndarray, rng: np.random.Generator | None,
                time: float | None = None, seen: tuple[np.ndarray, np.ndarray] | None = None) -> CameraFrame:
        """One camera frame of the pedestrians whose world joints (N, 16, 3) are given (row = index).

        ``data`` gives the camera pose and the arena; ``rng`` draws the noise and the random misses
        (None: an ideal, noise-free tracker); ``time`` defaults to ``data.time``. ``seen``: this frame's part
        of :meth:`visibility_frames` (its camera-frame joints and visibility, which it then owns), when the
        caller computed a step's frames at once.
        """
        cfg = self.config
        position, rotation, base_pose = self.pose(data)
        if seen is None:
            joints = np.ascontiguousarray(joints_world, dtype=np.float64)
            n = self._check_joints(joints)
            cam, visible = self._visibility(data, joints, n, position, rotation)
        else:
            cam, visible = seen
        if rng is not None and cfg.joint_dropout > 0:
            visible &= rng.random(visible.shape) >= cfg.joint_dropout
        detected = _detected(visible, cfg.min_joints)
        cam, visible = cam[detected], visible[detected]
        draw = rng.standard_normal(cam.shape) if rng is not None and len(detected) else _NO_DRAWS
        _measure(cam, visible, draw, self.fx, self.fy, cfg.pixel_noise,
                 self._stereo_k, cfg.depth_noise_floor)
        forward = rotation[2]
        frame = CameraFrame(time=float(data.time if time is None else time), index=detected, joints=cam,
                            visible=visible, position=position, yaw=math.atan2(forward[1], forward[0]),
                            rotation=rotation, base_pose=base_pose)
        if cfg.render_rgb:
            frame.rgb = self.render_rgb(data)
        return frame

    def _check_joints(self, joints: np.ndarray) -> int:
        if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3):
            raise ValueError(f"expected pedestrian joints of shape (N, {N_JOINTS}, 3), got {joints.shape}")
        n = len(joints)
        if n > len(self.pedestrian_geoms):
            raise ValueError(f"{n} pedestrians' joints given but the scene has bodies for "
                             f"{len(self.pedestrian_geoms)}")
        if not _all_finite(joints):
            raise ValueError("pedestrian joints contain NaN or inf; expected finite world positions")
        return n

    # -----------------------------------------------------------------------------------------
    def render_rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W, 3) uint8 image from the model's camera (created on first use; EGL)."""
        cfg = self.config
        if self._renderer is None:
            vis = self.model.vis.global_
            if cfg.width > vis.offwidth or cfg.height > vis.offheight:
                raise ValueError(f"RGB frames of {cfg.width} x {cfg.height} exceed the model's offscreen "
                                 f"buffer ({vis.offwidth} x {vis.offheight}); build the world with a larger "
                                 "render_size")
            self._renderer = mujoco.Renderer(self.model, height=cfg.height, width=cfg.width)
        self._renderer.update_scene(data, camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
