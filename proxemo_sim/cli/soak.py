"""``proxemo-sim soak``: random actions through resets for many steps (:mod:`proxemo_sim.envs.soak`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from proxemo_sim.envs.soak import SoakConfig, run_soak, soak_argv


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("soak", help="drive random actions through resets for N steps; report memory growth, NaN, "
                                    "MuJoCo warnings and exceptions (exit 1 on any)")
    p.add_argument("--env", default=SoakConfig.env, help="environment id")
    p.add_argument("--steps", type=int, default=SoakConfig.steps, help="env steps in all (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first reset and of the action space")
    p.add_argument("--num-pedestrians", type=int, default=SoakConfig.num_pedestrians, help="crowd size")
    p.add_argument("--perception", action=argparse.BooleanOptionalAction, default=True,
                   help="run the camera, tracker and ProxEmo classifier every step (default on)")
    p.add_argument("--classifier", default=SoakConfig.classifier, help="ProxEmo classifier with --perception")
    p.add_argument("--max-episode-steps", type=int, default=None,
                   help="end episodes after this many steps (default: the environment's time limit)")
    p.add_argument("--max-growth", type=float, default=SoakConfig.max_growth,
                   help="memory growth after the warm-up that fails the run, as a fraction (default 0.05)")
    p.add_argument("--sample-every", type=int, default=None, help="steps between memory samples "
                                                                  "(default steps/200, at least 10)")
    p.add_argument("--warmup-steps", type=int, default=None,
                   help="steps before the memory baseline (default 2%% of --steps, at least 1000, at most half)")
    p.add_argument("--json", metavar="FILE", help="write the report here (and FILE.provenance.json beside it)")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=_soak)


def _soak(args: argparse.Namespace) -> int:
    from proxemo_sim.files import atomic_write_text
    from proxemo_sim.provenance import provenance_record, write_provenance

    cfg = SoakConfig(env=args.env, steps=args.steps, seed=args.seed, num_pedestrians=args.num_pedestrians,
                     perception=args.perception, classifier=args.classifier,
                     max_episode_steps=args.max_episode_steps, max_growth=args.max_growth,
                     sample_every=args.sample_every, warmup_steps=args.warmup_steps).resolved()
    if args.json and Path(args.json).is_dir():
        raise ValueError(f"--json {args.json}: is a folder; expected a file name for the report")
    report = run_soak(cfg, progress=args.progress)
    argv = soak_argv(cfg, args.json)
    seeds = {"reset": cfg.seed, "action_space": cfg.seed}
    report["provenance"] = provenance_record("soak", report["config"], seeds, argv)
    memory = report["memory"]
    growth = "n/a" if report["memory_growth"] is None else f"{report['memory_growth']:+.2%}"
    print(f"{report['steps']} steps, {report['resets']} resets, {report['wall_s']:.0f} s; "
          f"NaN {report['nan']}, MuJoCo warnings {report['warnings']}, exceptions {report['exceptions']}, "
          f"physics faults {report['physics_faults']}; memory {memory['baseline_mb'] or 0:.1f} -> "
          f"{memory['final_mb']:.1f} MB ({growth}), peak {memory['peak_mb']:.1f} MB")
    if args.json:
        atomic_write_text(args.json, json.dumps(report, indent=2) + "\n")
        write_provenance(args.json, "soak", report["config"], seeds, argv)
        print(f"wrote {args.json}")
    for reason in report["failures"]:
        print(f"FAIL: {reason}")
    return 0 if report["passed"] else 1
