"""The layout a SocialNav recording opens on: the 3D world large, camera and plots beside it."""

from __future__ import annotations

import rerun.blueprint as rrb


def episode_blueprint() -> rrb.Blueprint:
    """3D world on the left (seen from above and behind the arena's -y side); camera, rewards, clearance and
    speed stacked on the right."""
    world = rrb.Spatial3DView(
        name="world", origin="world",
        eye_controls=rrb.EyeControls3D(position=(0.0, -14.0, 12.0), look_target=(0.0, 0.0, 0.0),
                                         eye_up=(0.0, 0.0, 1.0)),
        background=(20, 22, 28),
    )
    side = rrb.Vertical(
        rrb.Spatial2DView(name="robot camera", origin="world/robot/camera"),
        rrb.TimeSeriesView(name="reward terms", origin="scalars/reward"),
        rrb.TimeSeriesView(name="clearance (m)", origin="scalars/clearance"),
        rrb.TimeSeriesView(name="speed (m/s, rad/s)", origin="scalars/speed"),
        row_shares=[2, 1, 1, 1],
    )
    return rrb.Blueprint(rrb.Horizontal(world, side, column_shares=[3, 1]),
                         rrb.TimePanel(timeline="step"), collapse_panels=False)
