"""``proxemo-sim gaits ...``: make synthetic Emotion-Gait datasets and convert BVH walks."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    gaits = subparsers.add_parser("gaits", help="synthetic gait datasets (Emotion-Gait layout) and BVH files")
    sub = gaits.add_subparsers(dest="gaits_command", metavar="GAITS_COMMAND")

    def usage(_args: argparse.Namespace) -> int:
        gaits.print_help()
        return 2

    gaits.set_defaults(func=usage)

    make = sub.add_parser("make", help="generate gaits and write features.h5, labels.h5 and params.json")
    make.add_argument("--per-emotion", type=int, required=True, help="gaits per emotion")
    make.add_argument("--seed", type=int, required=True, help="random seed (same seed, same files)")
    make.add_argument("--out", type=Path, required=True, help="output folder")
    make.add_argument("--frames", type=int, default=75, help="frames per gait (default 75)")
    make.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30, the camera's)")
    make.add_argument("--max-heading-deg", type=float, default=15.0,
                      help="headings are uniform in +-this (default 15)")
    make.add_argument("--max-turn-rate-deg", type=float, default=0.0,
                      help="turn rates are uniform in +-this many deg/s (default 0: straight walks)")
    make.add_argument("--speed-matched", type=float, nargs="?", const=1.0, default=0.0, metavar="SHARE",
                      help="every emotion's walking speed from one distribution, so that speed says nothing; with "
                           "SHARE, only that share of each emotion's gaits (the last ones; the others are the "
                           "ordinary dataset's)")
    make.add_argument("--neutral-cues", nargs="+", default=(), metavar="CUE",
                      help="cues drawn as for a neutral walker whatever the emotion (an ablation): speed, walk_ratio, "
                           "arm_swing, elbow_flexion, trunk_pitch, head_pitch, jitter, stomp")
    make.add_argument("--overwrite", action="store_true", help="replace an existing dataset in --out")
    make.set_defaults(func=_make)

    from_bvh = sub.add_parser("from-bvh", help="cut BVH walks into gaits of the Emotion-Gait layout")
    from_bvh.add_argument("files", type=Path, nargs="+", help="BVH files")
    from_bvh.add_argument("--emotion", required=True, help="the walks' emotion: happy, sad, angry, neutral")
    from_bvh.add_argument("--out", type=Path, required=True, help="output folder")
    from_bvh.add_argument("--fps", type=float, default=30.0, help="resample to this rate (default 30)")
    from_bvh.add_argument("--window", type=int, default=75, help="frames per gait (default 75)")
    from_bvh.add_argument("--stride", type=int, default=None,
                          help="frames between gait starts (default: the window)")
    from_bvh.add_argument("--start-frame", default="auto",
                          help="file frames to drop at the start, or 'auto' to detect a lead-in (default)")
    from_bvh.add_argument("--mapping", type=Path, default=None,
                          help="JSON {our joint name: BVH joint name} for joints the names miss")
    from_bvh.add_argument("--overwrite", action="store_true", help="replace an existing dataset in --out")
    from_bvh.set_defaults(func=_from_bvh)

    to_bvh = sub.add_parser("to-bvh", help="write one gait of a dataset as a BVH file")
    to_bvh.add_argument("features", type=Path, help="features.h5")
    to_bvh.add_argument("key", help="gait key")
    to_bvh.add_argument("--out", type=Path, required=True, help="BVH file to write")
    to_bvh.add_argument("--fps", type=float, default=30.0, help="frame rate of the gait (default 30)")
    to_bvh.set_defaults(func=_to_bvh)


def _make(args: argparse.Namespace) -> int:
    from proxemo_sim.gait.dataset import FEATURES_FILE, synthesize_gaits, write_emotion_gait

    if (args.out / FEATURES_FILE).exists() and not args.overwrite:
        raise ValueError(f"{args.out / FEATURES_FILE} exists; pass --overwrite to replace the dataset")
    gaits, params = synthesize_gaits(args.per_emotion, args.seed, n_frames=args.frames, fps=args.fps,
                                     max_heading_deg=args.max_heading_deg,
                                     max_turn_rate_deg=args.max_turn_rate_deg, progress=True,
                                     speed_matched=args.speed_matched, neutral_cues=tuple(args.neutral_cues))
    write_emotion_gait(args.out, gaits, params)
    print(f"wrote {len(gaits)} gaits to {args.out}")
    return 0


def _from_bvh(args: argparse.Namespace) -> int:
    from proxemo_sim.files import read_json
    from proxemo_sim.gait.bvh import load_bvh
    from proxemo_sim.gait.dataset import FEATURES_FILE, gaits_from_walk, write_emotion_gait
    from proxemo_sim.gait.skeleton import EMOTIONS

    if args.emotion not in EMOTIONS:
        raise ValueError(f"--emotion must be one of {EMOTIONS}, got {args.emotion!r}")
    if (args.out / FEATURES_FILE).exists() and not args.overwrite:
        raise ValueError(f"{args.out / FEATURES_FILE} exists; pass --overwrite to replace the dataset")
    start = args.start_frame if args.start_frame == "auto" else _int_arg(args.start_frame, "--start-frame")
    mapping = None
    if args.mapping is not None:
        if not args.mapping.is_file():
            raise FileNotFoundError(f"mapping file {args.mapping} not found")
        mapping = read_json(args.mapping)
        if not isinstance(mapping, dict):
            raise ValueError(f"{args.mapping}: expected a JSON object of our joint name -> BVH joint name(s)")
    gaits, params = [], {}
    for path in args.files:
        motion = load_bvh(path, mapping=mapping, fps=args.fps, start_frame=start)
        got, got_params = gaits_from_walk(motion.joints, path.stem, EMOTIONS.index(args.emotion), motion.fps,
                                          window=args.window, stride=args.stride)
        for p in got_params.values():
            p.update(source=str(path), start_frame=motion.start_frame, units=motion.units)
        gaits += got
        params.update(got_params)
        print(f"{path}: {len(got)} gaits (dropped {motion.start_frame} lead-in frames, units {motion.units})")
    write_emotion_gait(args.out, gaits, params)
    print(f"wrote {len(gaits)} gaits to {args.out}")
    return 0


def _int_arg(text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"{what} must be an integer or 'auto', got {text!r}") from None


def _to_bvh(args: argparse.Namespace) -> int:
    import numpy as np

    from proxemo_sim.gait.bvh import save_bvh
    from proxemo_sim.gait.dataset import open_h5, read_gait_array
    from proxemo_sim.gait.views import yup_to_zup

    if not args.features.is_file():
        raise FileNotFoundError(f"features file {args.features} not found")
    with open_h5(args.features) as f:
        keys = list(f.keys())
        if args.key not in keys:
            raise ValueError(f"no gait {args.key!r} in {args.features} (first keys: {keys[:5]})")
        joints = read_gait_array(f, args.key, args.features)
    if not np.isfinite(joints).all():
        raise ValueError(f"{args.features}: gait {args.key!r} contains NaN or infinite values")
    save_bvh(args.out, yup_to_zup(joints), args.fps)
    print(f"wrote {args.out}")
    return 0
