"""Coordinate frames, view angles and view groups.

Three frames are used for gaits:

* **world**: the simulator's frame, metres, z up. A walker with heading 0 walks along +x, its left is +y.
* **y-up**: the frame of BVH files and of the Emotion-Gait HDF5 files. It is a rotation of the world frame
  (a cyclic permutation of the axes): world x (forward) is y-up z, world y (left) is y-up x, world z (up) is
  y-up y. So a walker facing +z in a BVH file walks along +x in the simulator.
* **camera**: x to the right of the image, y up, z forward along the optical axis (metres). Note that this
  frame is left-handed (it is the world seen through a camera, x = right = -left); a camera that does not
  pitch or roll is assumed, so the camera's y is the world's z.

View angle (REFERENCE section 1): the angle, counter-clockwise seen from above, from the direction
"pedestrian to camera" to the pedestrian's walking direction. 0 deg: walking straight toward the camera,
180 deg: walking away. With the camera looking along world +x, a walker at 90 deg moves to the camera's
right (image +x), one at 270 deg to its left. View groups are 90 deg bins centred on 0, 90, 180 and 270 deg:
group index 0 = front [-45, 45), 1 = [45, 135), 2 = back [135, 225), 3 = [225, 315); the paper's groups
1..4 are these indices plus one.
"""

from __future__ import annotations

import math

import numba
import numpy as np

YUP_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Rotation matrix taking y-up coordinates (column vectors) to world (z-up) coordinates."""
WORLD_TO_YUP = YUP_TO_WORLD.T

N_VIEW_GROUPS = 4
VIEW_GROUP_CENTRES_DEG = (0.0, 90.0, 180.0, 270.0)


def yup_to_zup(points: np.ndarray) -> np.ndarray:
    """Convert (..., 3) points from the y-up file frame to the simulator's z-up frame."""
    points = np.asarray(points)
    _check_xyz(points, "points")
    return points[..., [2, 0, 1]]


def zup_to_yup(points: np.ndarray) -> np.ndarray:
    """Convert (..., 3) points from the simulator's z-up frame to the y-up file frame."""
    points = np.asarray(points)
    _check_xyz(points, "points")
    return points[..., [1, 2, 0]]


def view_angle(walk_dir_xy, ped_xy, cam_xy) -> float | np.ndarray:
    """Angle in degrees in [0, 360) between the walking direction and the direction to the camera.

    All arguments are horizontal world vectors (x, y); arrays of shape (..., 2) broadcast and give an array.
    0 means walking straight toward the camera (see the module docstring for the sign).
    """
    walk = _as_xy(walk_dir_xy, "walk_dir_xy")
    to_cam = _as_xy(cam_xy, "cam_xy") - _as_xy(ped_xy, "ped_xy")
    if np.any(np.linalg.norm(walk, axis=-1) < 1e-12):
        raise ValueError("view_angle: walk_dir_xy has zero length; expected a non-zero walking direction")
    if np.any(np.linalg.norm(to_cam, axis=-1) < 1e-12):
        raise ValueError("view_angle: the pedestrian stands on the camera (ped_xy == cam_xy)")
    cross = to_cam[..., 0] * walk[..., 1] - to_cam[..., 1] * walk[..., 0]
    dot = np.sum(to_cam * walk, axis=-1)
    angle = np.mod(np.degrees(np.arctan2(cross, dot)), 360.0)
    # mod can return exactly 360.0 for tiny negative angles; fold that back to 0.
    angle = np.where(angle >= 360.0, 0.0, angle)
    return float(angle) if np.ndim(angle) == 0 else angle


@numba.njit(cache=True)
def view_angle_of(to_cam_x, to_cam_y, walk_x, walk_y):
    """:func:`view_angle` for one person inside compiled code: degrees in [0, 360) from the vector to the
    camera (``to_cam``) to the walking direction (``walk``), the same arithmetic; no checks."""
    cross = to_cam_x * walk_y - to_cam_y * walk_x
    angle = math.degrees(math.atan2(cross, to_cam_x * walk_x + to_cam_y * walk_y)) % 360.0
    return 0.0 if angle >= 360.0 else angle


@numba.njit(cache=True)
def view_group_of(angle_deg, n_groups):
    """:func:`view_group` of one angle inside compiled code (the same centred bins and arithmetic)."""
    width = 360.0 / n_groups
    return int(math.floor(((angle_deg + width / 2) % 360.0) / width)) % n_groups


def view_group(angle_deg, n_groups: int = N_VIEW_GROUPS) -> int | np.ndarray:
    """View group index of a view angle in degrees (any real value, taken modulo 360).

    Bins are centred: [-45, 45) -> 0 (front), [45, 135) -> 1, [135, 225) -> 2 (back), [225, 315) -> 3.
    Other ``n_groups`` (the paper also tries 6 and 8) split the circle likewise, bin 0 centred on 0 deg.
    """
    if isinstance(n_groups, bool) or not isinstance(n_groups, (int, np.integer)) or n_groups < 1:
        raise ValueError(f"view_group: n_groups must be a positive integer, got {n_groups!r}")
    angle = np.asarray(angle_deg, dtype=float)
    if not np.all(np.isfinite(angle)):
        raise ValueError(f"view_group: angle must be finite degrees, got {angle_deg!r}")
    width = 360.0 / n_groups
    group = (np.floor(np.mod(angle + width / 2, 360.0) / width).astype(int)) % n_groups
    return int(group) if group.ndim == 0 else group


def world_to_camera_matrix(cam_yaw: float) -> np.ndarray:
    """3x3 matrix R with camera = R @ (world - cam_pos) for a level camera whose optical axis has yaw cam_yaw.

    cam_yaw is in radians, counter-clockwise from world +x.
    """
    c, s = np.cos(cam_yaw), np.sin(cam_yaw)
    forward = np.array([c, s, 0.0])
    right = np.array([s, -c, 0.0])  # forward rotated by -90 deg about z
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([right, up, forward])


def to_camera_frame(joints_zup: np.ndarray, cam_pos, cam_yaw: float) -> np.ndarray:
    """Express (..., 3) world points (z up, metres) in the camera frame (x right, y up, z forward).

    cam_pos is the camera's world position (3,), cam_yaw the yaw of its optical axis in radians.
    """
    joints = np.asarray(joints_zup)
    _check_xyz(joints, "joints_zup")
    pos = np.asarray(cam_pos, dtype=float)
    if pos.shape != (3,) or not np.all(np.isfinite(pos)):
        raise ValueError(f"to_camera_frame: cam_pos must be 3 finite numbers, got {cam_pos!r}")
    if not np.isfinite(cam_yaw):
        raise ValueError(f"to_camera_frame: cam_yaw must be finite radians, got {cam_yaw!r}")
    rot = world_to_camera_matrix(float(cam_yaw))
    out = (joints - pos) @ rot.T
    return out.astype(joints.dtype if np.issubdtype(joints.dtype, np.floating) else np.float64, copy=False)


def _check_xyz(points: np.ndarray, what: str) -> None:
    if points.ndim < 1 or points.shape[-1] != 3:
        raise ValueError(f"{what} must have a last axis of size 3 (x, y, z), got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{what} contains NaN or infinite values")


def _as_xy(value, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] not in (2, 3):
        raise ValueError(f"view_angle: {what} must be an (x, y) vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"view_angle: {what} contains NaN or infinite values")
    return arr[..., :2]
