"""The layout a SocialNav recording opens on: the 3D world large, camera (when recorded), plots and the
colour key beside it."""

from __future__ import annotations

import rerun.blueprint as rrb


def episode_blueprint(camera_frames: bool = False) -> rrb.Blueprint:
    """3D world on the left, its eye following the robot from above and behind; on the right the robot camera
    (only when its frames are recorded), rewards, clearance, speed and the legend."""
    world = rrb.Spatial3DView(
        name="world", origin="world",
        eye_controls=rrb.EyeControls3D(position=(-6.0, -6.0, 7.0), look_target=(0.0, 0.0, 0.0),
                                         eye_up=(0.0, 0.0, 1.0), tracking_entity="world/robot"),
        background=(20, 22, 28),
    )
    panels = [rrb.Spatial2DView(name="robot camera", origin="world/robot/camera")] if camera_frames else []
    panels += [rrb.TimeSeriesView(name="reward terms", origin="scalars/reward"),
               rrb.TimeSeriesView(name="clearance (m)", origin="scalars/clearance"),
               rrb.TimeSeriesView(name="speed (m/s, rad/s)", origin="scalars/speed"),
               rrb.TextDocumentView(name="legend", origin="legend")]
    shares = ([2] if camera_frames else []) + [1, 1, 1, 1]
    side = rrb.Vertical(*panels, row_shares=shares)
    return rrb.Blueprint(rrb.Horizontal(world, side, column_shares=[3, 1]),
                         rrb.TimePanel(timeline="step"), collapse_panels=False)
