"""``proxemo-sim eval``: score a policy on an environment over seeded episodes."""

from __future__ import annotations

import argparse
from pathlib import Path

from proxemo_sim.envs.registration import DEFAULT_ENV


def register(sub: argparse._SubParsersAction) -> None:
    ev = sub.add_parser("eval", help="evaluate a policy: social-navigation metrics with 95%% intervals")
    ev.add_argument("--policy", required=True,
                    help="scripted policy (greedy, dwa, dwa-fixed, dwa-fixed-1m, dwa-facing, dwa-proxemo, "
                         "dwa-oracle), a shipped agent (ppo_mixed_cautious, ppo_mixed_history, ppo_mixed_shield, "
                         "ppo_mixed_v4; "
                         "ppo_mixed_v3 for v3; ppo_socialnav_v1, ppo_socialnav_emotions_v1 for v1; ppo_socialnav, "
                         "ppo_socialnav_emotions for v0; policies/README.md) or an agent folder")
    ev.add_argument("--env", default=DEFAULT_ENV, help="environment id")
    ev.add_argument("--episodes", type=int, default=20, help="episodes (seeds SEED .. SEED+N-1)")
    ev.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    ev.add_argument("--json", metavar="OUT", help="write the figures and the per-episode results here")
    ev.add_argument("--engine", default="local", choices=["local", "ray"],
                    help="where the episodes run: in this process, or as Ray tasks (a local Ray, or the cluster "
                    "named by RAY_ADDRESS; needs the extra proxemo-sim[ray])")
    ev.add_argument("--workers", type=int, metavar="N",
                    help="CPUs of a local Ray (default: all cores); unused with RAY_ADDRESS or --engine local")
    ev.add_argument("--resume", action="store_true",
                    help="keep the episodes an interrupted run with the same --json finished (JSON.episodes.jsonl) "
                         "and run only the rest")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.set_defaults(func=_eval)

    ep = sub.add_parser("eval-perception",
                        help="the classifier in the loop: emotion and view-group accuracy on the windows the "
                             "robot's camera delivers, per camera imperfection, with 95%% intervals")
    ep.add_argument("--env", default=DEFAULT_ENV, help="environment id")
    ep.add_argument("--episodes", type=int, default=6, help="episodes (seeds SEED .. SEED+N-1)")
    ep.add_argument("--seed", type=int, default=100, help="seed of the first episode")
    ep.add_argument("--num-pedestrians", type=int, default=None, help="crowd size (default: the scenario's)")
    ep.add_argument("--classifier", nargs="+", default=["fast", "lstm"],
                    help="shipped classifiers (fast, lstm, full, fast_v1, lstm_v1, lstm_v2, fast_v0) or model folders")
    ep.add_argument("--variants", nargs="+", default=None,
                    help="camera variants (default: all; perfect, field_of_view, occlusion, joint_dropout, "
                         "pixel_noise, depth_noise, camera, camera_raw_frame, camera_tracker_errors)")
    ep.add_argument("--policy", default="stand",
                    help="what drives the robot: stand (zero action) or a policy of proxemo-sim eval")
    ep.add_argument("--max-steps", type=int, default=None, help="steps per episode (default: the time limit)")
    ep.add_argument("--offline-data", metavar="DIR", default=None,
                    help="also score each classifier offline on this gaits folder (all gaits, 1000 random views, "
                         "seed 0; e.g. fresh gaits of `gaits make`), printed beside the in-loop figures")
    ep.add_argument("--json", metavar="OUT", help="write the figures here")
    ep.add_argument("--no-progress", action="store_true", help="no progress bar")
    ep.set_defaults(func=_eval_perception)

    hv = sub.add_parser("harvest-windows",
                        help="record the windows the robot's camera delivers, with their truth, as training data "
                             "for the classifiers (.npz)")
    hv.add_argument("--out", required=True, help="the .npz file to write")
    hv.add_argument("--episodes", type=int, default=30, help="episodes per scenario and robot behaviour")
    hv.add_argument("--seed", type=int, default=10000, help="first episode seed (keep away from evaluation seeds)")
    hv.add_argument("--version", default=None,
                    help="environment version whose scenes are driven (default: the newest; the shipped v2 "
                         "classifiers and the v5 LSTM were trained on v2's)")
    hv.add_argument("--no-progress", action="store_true", help="no progress bar")
    hv.set_defaults(func=_harvest)


def _eval(args: argparse.Namespace) -> int:
    import json

    from proxemo_sim.cli import CliError
    from proxemo_sim.eval.runner import MissingExtraError, evaluate
    from proxemo_sim.files import atomic_write_text

    if args.resume and not args.json:
        raise CliError("--resume needs --json: the finished episodes are kept beside that file")
    journal = f"{args.json}.episodes.jsonl" if args.json else None
    try:
        result = evaluate(args.policy, args.env, args.episodes, seed=args.seed, engine=args.engine,
                          progress=not args.no_progress, workers=args.workers, journal=journal, resume=args.resume)
    except (MissingExtraError, ConnectionError) as exc:
        raise CliError(str(exc)) from exc
    for key, value in result.items():
        if isinstance(value, dict) and "mean" in value:
            low, high = value["ci95"]
            print(f"{key:<38} {value['mean']:9.3f}   95% CI [{low:.3f}, {high:.3f}]   n={value['n']}")
    if args.json:
        from proxemo_sim.provenance import write_command_provenance

        atomic_write_text(args.json, json.dumps(result, indent=2, allow_nan=True) + "\n")
        record = write_command_provenance(args.json, args, seeds=[args.seed + i for i in range(args.episodes)])
        Path(journal).unlink(missing_ok=True)  # the episodes are in the JSON now
        print(f"wrote {args.json} and {record}")
    return 0


def _eval_perception(args: argparse.Namespace) -> int:
    import json

    from proxemo_sim.eval.perception_accuracy import VARIANTS, collect, format_table, summarise
    from proxemo_sim.files import atomic_write_text

    variants = tuple(args.variants) if args.variants else VARIANTS
    if args.num_pedestrians is not None and not 0 <= args.num_pedestrians <= 256:
        raise ValueError(f"--num-pedestrians must be in [0, 256], got {args.num_pedestrians}")
    kwargs = {} if args.num_pedestrians is None else {"num_pedestrians": args.num_pedestrians}
    records = collect(args.env, args.episodes, seed=args.seed, classifiers=tuple(args.classifier),
                      variants=variants, policy=args.policy, max_steps=args.max_steps, env_kwargs=kwargs,
                      progress=not args.no_progress)
    summary = summarise(records, tuple(args.classifier), variants)
    print(f"{args.env}, {args.episodes} episodes from seed {args.seed}, robot: {args.policy}; "
          "accuracy over classified windows (one per ready track and classifier run)")
    print(format_table(summary))
    offline = {}
    if args.offline_data:
        from proxemo_sim.proxemo.classifier import resolve_model_dir
        from proxemo_sim.proxemo.evaluate import evaluate

        print(f"offline, on {args.offline_data} (all gaits, 1000 random views, seed 0):")
        for name in args.classifier:
            figures, _ = evaluate(resolve_model_dir(name), args.offline_data, split="all", max_samples=1000,
                                  seed=0, progress=False)
            offline[name] = {k: figures[k] for k in ("emotion_accuracy", "view_group_accuracy", "mean_accuracy",
                                                     "n_samples", "data_sha256")}
            print(f"  {name[-16:]:<16} emotion {100 * figures['emotion_accuracy']:5.1f} %   view group "
                  f"{100 * figures['view_group_accuracy']:5.1f} %")
    if not records.variant:
        print("no track held a full 75-frame window: run longer episodes (--max-steps) or more of them")
    if args.json:
        from proxemo_sim.provenance import write_command_provenance

        result = {"env": args.env, "episodes": args.episodes, "seed": args.seed, "policy": args.policy,
                  "num_pedestrians": args.num_pedestrians, "classifiers": summary, "offline": offline}
        atomic_write_text(args.json, json.dumps(result, indent=2, allow_nan=True) + "\n")
        record = write_command_provenance(args.json, args, seeds=[args.seed + i for i in range(args.episodes)])
        print(f"wrote {args.json} and {record}")
    return 0


def _harvest(args: argparse.Namespace) -> int:
    import io

    import numpy as np

    from proxemo_sim.eval.perception_accuracy import harvest_training_mix
    from proxemo_sim.files import atomic_write_bytes

    if not str(args.out).endswith(".npz"):
        raise ValueError(f"--out must name an .npz file, got {args.out!r}")
    if args.episodes < 1:
        raise ValueError(f"--episodes must be a positive integer, got {args.episodes}")
    if args.version is not None:
        from proxemo_sim.envs.registration import latest_ids

        latest_ids(args.version)  # an unknown version fails before any episode runs
    data = harvest_training_mix(args.episodes, args.seed, progress=not args.no_progress, version=args.version)
    buffer = io.BytesIO()
    np.savez(buffer, **data)
    atomic_write_bytes(args.out, buffer.getvalue())
    counts = np.bincount(data["emotion"], minlength=4).tolist()
    print(f"wrote {args.out}: {len(data['emotion'])} windows (happy, sad, angry, neutral: {counts})")
    return 0
