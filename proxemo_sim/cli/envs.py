"""Commands of the environment stage: ``demo`` (one recorded episode) and ``bench``."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from proxemo_sim.envs.registration import DEFAULT_ENV

# The demo drives with the proxemic planner once the planners exist; the greedy controller before.
DEMO_POLICY = "dwa-proxemo" if importlib.util.find_spec("proxemo_sim.policies.scripted") is not None else "greedy"


def register(sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser("demo", help="run one seeded episode, record it for rerun and print its metrics")
    demo.add_argument("--env", default=DEFAULT_ENV, help="environment id")
    demo.add_argument("--seed", type=int, default=0, help="episode seed")
    demo.add_argument("--policy", default=DEMO_POLICY,
                      help="greedy, dwa, dwa-fixed, dwa-fixed-1m, dwa-facing, dwa-proxemo, dwa-oracle or a saved agent "
                           f"folder (default {DEMO_POLICY})")
    sink = demo.add_mutually_exclusive_group()
    sink.add_argument("--out", metavar="FILE.rrd", default=None,
                      help="recording to write (default runs/demo/<env>-seed<N>.rrd)")
    sink.add_argument("--connect", metavar="URL", nargs="?", const="", default=None,
                      help="stream to a running rerun viewer (default URL: the local viewer)")
    sink.add_argument("--serve", action="store_true",
                      help="serve the recording to a web viewer from this process (Ctrl-C ends it)")
    demo.add_argument("--camera-frames", action="store_true", help="also record the mast camera's RGB frames")
    demo.add_argument("--max-steps", type=int, default=None, help="end the episode after this many steps")
    demo.add_argument("--gif", metavar="FILE.gif", default=None,
                      help="also write the episode as an animated GIF: top-down view and robot camera side by side")
    demo.add_argument("--compare", metavar="POLICY", default=None,
                      help="also drive the same seeded episode with this policy (not recorded) and print how close "
                           "each came to people, side by side")
    demo.set_defaults(func=_demo)

    bench = sub.add_parser("bench", help="time the simulation's stages; prints a table, writes JSON")
    bench.add_argument("--json", metavar="FILE", help="write the figures to this JSON file")
    bench.add_argument("--steps", type=int, default=1000, help="env steps to time (after warm-up)")
    bench.add_argument("--pedestrians", type=int, nargs="+", default=[5, 10],
                       help="crowd sizes for the timed scene (the last one gives the top-level figures)")
    bench.add_argument("--no-vector", action="store_true", help="skip the vector-env throughput runs")
    bench.add_argument("--no-full", action="store_true",
                       help="skip the full-perception configuration (camera, ProxEmo, costmap)")
    bench.add_argument("--scenario", default="social_nav", help="scenario name or TOML path")
    bench.add_argument("--quick", action="store_true", help="fewer repetitions (for smoke tests)")
    bench.set_defaults(func=_bench)


def _demo(args: argparse.Namespace) -> int:
    from proxemo_sim.viz.blueprint import episode_blueprint
    from proxemo_sim.viz.episode import (
        check_env_id,
        default_recording_path,
        format_metrics,
        new_recording,
        record_to_file,
        run_episode,
    )
    from proxemo_sim.viz.rerun_logger import RecorderConfig

    check_env_id(args.env)
    compared = None
    if args.compare is not None:
        from proxemo_sim.eval.runner import load_policy

        compared = load_policy(args.compare, args.env)  # a bad name fails before the episode runs
    config = RecorderConfig(camera_frames=args.camera_frames)
    if args.connect is None and not args.serve:
        path = default_recording_path(args.env, args.seed) if args.out is None else Path(args.out)
        result = record_to_file(path, args.env, args.policy, args.seed, config, max_steps=args.max_steps,
                                gif=args.gif)
        print(format_metrics(result))
        if compared is not None:
            print(_comparison(args, result, compared))
        print(f"recording: {path} (open it with: rerun {path})")
        if args.gif:
            print(f"animation: {args.gif}")
        return 0
    rec = new_recording(args.env, args.policy, args.seed)
    if args.serve:
        import time

        import rerun as rr

        url = rec.serve_grpc(default_blueprint=episode_blueprint(camera_frames=args.camera_frames))
        rr.serve_web_viewer(connect_to=url, open_browser=False)
        print(f"serving the recording at {url} (web viewer on http://localhost:9090); Ctrl-C ends it")
    else:
        rec.connect_grpc(args.connect or None, default_blueprint=episode_blueprint(camera_frames=args.camera_frames))
    result = run_episode(rec, args.env, args.policy, args.seed, config, max_steps=args.max_steps, gif=args.gif)
    print(format_metrics(result))
    if compared is not None:
        print(_comparison(args, result, compared))
    try:
        rec.flush()
    except RuntimeError as exc:  # rerun reports an unreachable viewer when flushing
        rec.disconnect()
        raise ValueError(f"could not send the recording to a rerun viewer ({exc}); start one with "
                         "`rerun`, or write a file with --out") from None
    if args.serve:
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    rec.disconnect()
    return 0


def _comparison(args: argparse.Namespace, result: dict, compared: tuple) -> str:
    """The demo's episode driven again by ``--compare``'s policy (``compared``: what ``load_policy`` gave):
    outcome, closest approach, comfort intrusions."""
    from proxemo_sim.eval.runner import run_episode

    policy, needed = compared
    kwargs = {**needed, **({} if args.max_steps is None else {"max_episode_steps": args.max_steps})}
    other = run_episode(args.compare, args.env, args.seed, env_kwargs=kwargs, policy=policy)
    outcome = "success" if other["success"] else ("collision" if other["collision"] else "timeout")
    lines = [f"the same episode (seed {args.seed}) with {args.compare}: {outcome}",
             f"  {'':<28}{args.policy:>14}{args.compare:>14}",
             f"  {'closest to a person (m)':<28}{result['min_clearance']:>14.2f}{other['min_clearance']:>14.2f}",
             f"  {'steps in a comfort space':<28}{result['comfort_intrusion_rate']:>14.1%}"
             f"{other['comfort_intrusion_rate']:>14.1%}"]
    return "\n".join(lines)


def _bench(args: argparse.Namespace) -> int:
    from proxemo_sim.bench import run_bench

    run_bench(scenario=args.scenario, steps=args.steps, pedestrians=args.pedestrians, json_path=args.json,
              quick=args.quick, vector=not args.no_vector, full=not args.no_full)
    return 0
