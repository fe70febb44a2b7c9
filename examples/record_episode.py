"""Record one SocialNav episode to rerun: a viewer, a .rrd file, or a web viewer.

    .venv/bin/python examples/record_episode.py                      # spawns the rerun viewer
    .venv/bin/python examples/record_episode.py --save runs/examples/episode.rrd --policy dwa-proxemo
    .venv/bin/python examples/record_episode.py --smoke              # what CI runs (a short file)

``--save/--connect/--serve/--headless/--stdout/--url`` are rerun's own script options
(``rr.script_add_args``); ``rr.script_setup`` gives the recording stream, handed to the logger
explicitly. Entities, timelines and the layout are described in ``proxemo_sim.viz.rerun_logger``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import rerun as rr
from _args import build_parser, from_namespace


@dataclass
class Args:
    """Record one SocialNav episode to rerun."""

    env_id: str = "proxemo_sim/SocialNav-v6"
    """Gymnasium id of the environment"""
    policy: str = "dwa-proxemo"
    """greedy, dwa, dwa-fixed, dwa-fixed-1m, dwa-facing, dwa-proxemo, dwa-oracle or a saved agent folder"""
    seed: int = 0
    """episode seed"""
    max_steps: int | None = None
    """end the episode after this many steps (None: the registered limit)"""
    camera_frames: bool = False
    """also log the mast camera's RGB frames (EGL rendering)"""
    smoke: bool = False
    """a few seconds' run for CI: 10 steps with camera frames, saved to runs/examples/smoke.rrd unless --save"""


def main(args: Args, rerun_args: argparse.Namespace) -> dict:
    from proxemo_sim.viz.blueprint import episode_blueprint
    from proxemo_sim.viz.episode import format_metrics, run_episode
    from proxemo_sim.viz.rerun_logger import RecorderConfig

    if args.smoke:
        args.max_steps, args.camera_frames = 10, True
        if not (rerun_args.save or rerun_args.connect or rerun_args.serve or rerun_args.stdout):
            rerun_args.save = "runs/examples/smoke.rrd"
    if rerun_args.save:
        Path(rerun_args.save).parent.mkdir(parents=True, exist_ok=True)
    rec = rr.script_setup(rerun_args, "proxemo_sim", recording_id=f"{args.env_id.split('/')[-1]}-seed{args.seed}",
                          default_blueprint=episode_blueprint())
    result = run_episode(rec, args.env_id, args.policy, args.seed, RecorderConfig(camera_frames=args.camera_frames),
                         max_steps=args.max_steps)
    rec.flush()
    rec.disconnect()
    print(format_metrics(result))
    if rerun_args.save:
        print(f"recording: {rerun_args.save}")
    return result


if __name__ == "__main__":
    parser = build_parser(Args)
    rr.script_add_args(parser)
    namespace = parser.parse_args()
    main(from_namespace(Args, namespace), namespace)
