"""``proxemo-sim train-proxemo``, ``eval-proxemo`` and ``classify``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


def register(subparsers) -> None:
    from proxemo_sim.proxemo.config import TrainConfig  # torch-free: --help stays fast

    d = TrainConfig()
    tr = subparsers.add_parser("train-proxemo", help="train a gait emotion classifier (full, fast or lstm)",
                               formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    tr.add_argument("--data", type=Path, required=True, help="dataset folder with features.h5 and labels.h5")
    tr.add_argument("--model", choices=("full", "fast", "lstm"), required=True)
    tr.add_argument("--out", type=Path, required=True, help="output folder (weights, config, checkpoints)")
    tr.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    tr.add_argument("--n-groups", type=int, default=d.n_groups, choices=(4, 6, 8))
    tr.add_argument("--seed", type=int, default=d.seed)
    tr.add_argument("--epochs", type=int, default=d.epochs)
    tr.add_argument("--batch-size", type=int, default=d.batch_size)
    tr.add_argument("--lr", type=float, default=d.lr)
    tr.add_argument("--beta1", type=float, default=d.beta1)
    tr.add_argument("--beta2", type=float, default=d.beta2)
    tr.add_argument("--weight-decay", type=float, default=d.weight_decay)
    tr.add_argument("--input", choices=("minmax", "root_relative", "window_relative"), default=None,
                    help="what the model reads: the released min-max image, joints relative to each frame's root, "
                         "or relative to the window's mean root (travel kept) (default: minmax for "
                         "full and fast, root_relative for lstm)")
    tr.add_argument("--grad-clip", type=float, default=d.grad_clip,
                    help="clip the gradient's L2 norm to this (0: no clipping, the paper's setting)")
    tr.add_argument("--lr-decay", type=float, default=d.lr_decay,
                    help="fraction of lr removed per decay step")
    tr.add_argument("--decay-every", type=int, default=d.decay_every, help="epochs between lr decays")
    tr.add_argument("--samples-per-epoch", type=int, default=d.samples_per_epoch,
                    help="views per epoch (0: the whole augmented training set)")
    tr.add_argument("--split", type=_floats, default=list(d.split), help="train,val,test gait fractions")
    tr.add_argument("--train-angles", type=_floats, default=d.train_angles, help="degrees, comma-separated")
    tr.add_argument("--test-angles", type=_floats, default=d.test_angles)
    tr.add_argument("--train-distances", type=_floats, default=d.train_distances, help="metres")
    tr.add_argument("--test-distances", type=_floats, default=d.test_distances)
    tr.add_argument("--no-augment", action="store_true", help="train without the robustness augmentation")
    tr.add_argument("--camera-augment", action="store_true",
                    help="add the robot camera's imperfections to the training views: keypoint and depth noise "
                         "at a random distance, joint misses (up to 10%%), body parts hidden for a run of "
                         "frames (30%% of windows)")
    tr.add_argument("--convention-augment", type=float, default=0.0, metavar="AMOUNT",
                    help="move the spine, neck, head, hip and shoulder joints as other skeletons place them "
                         "(0: off, the default; 1: the spread between our skeleton and the CMU files'; "
                         "docs/gaits.md)")
    tr.add_argument("--model-kwargs", type=json.loads, default={},
                    help='the network\'s size arguments as JSON, e.g. \'{"per_group": 16}\' for a wider fast model')
    tr.add_argument("--loop-data", type=Path, default=None,
                    help="windows the robot's camera delivered (.npz of eval-perception --harvest), mixed into "
                         "each batch")
    tr.add_argument("--loop-share", type=float, default=d.loop_share, help="share of each batch from --loop-data")
    tr.add_argument("--loop-val-data", type=Path, default=None,
                    help="held-out loop windows scored after each epoch")
    tr.add_argument("--val-samples", type=int, default=d.val_samples)
    tr.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help="steps")
    tr.add_argument("--time-limit-min", type=float, default=d.time_limit_min,
                    help="stop cleanly after this many minutes (0: no limit); resume later with --resume")
    tr.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads")
    tr.add_argument("--device", choices=("cpu", "cuda", "auto"), default=d.device,
                    help="where to train (auto: a CUDA GPU if torch sees one)")
    tr.add_argument("--init-from", type=Path, default=None,
                    help="model folder whose weights start the run (same kind, groups and input)")
    tr.add_argument("--precision", choices=("auto", "fp32", "bf16"), default=d.precision,
                    help="auto: bf16 autocast where the hardware runs bf16 natively (a CPU with AVX-512 BF16 or "
                         "AMX, a GPU with bf16 units), else fp32; bf16 elsewhere is emulated and slower")
    tr.add_argument("--label-order", default=",".join(d.label_order),
                    help="emotion named by each integer label in labels.h5")
    tr.add_argument("--no-progress", action="store_true")
    tr.set_defaults(func=_train)

    ev = subparsers.add_parser("eval-proxemo",
                               help="evaluate a trained classifier on held-out gaits and views")
    ev.add_argument("--model", required=True, help="model folder, or a shipped name (full, fast, lstm)")
    ev.add_argument("--data", type=Path, required=True, help="dataset folder with features.h5 and labels.h5")
    ev.add_argument("--json", type=Path, required=True, help="where to write the figures (JSON)")
    ev.add_argument("--png", type=Path, default=None, help="confusion-matrix PNG (default: beside --json)")
    ev.add_argument("--split", default="test", choices=("train", "val", "test", "all"),
                    help="gaits to use: a part of the model's split, or all gaits of --data")
    ev.add_argument("--angles", type=_floats, default=None, help="view angles (default: the test angles)")
    ev.add_argument("--distances", type=_floats, default=None, help="distances (default: the test distances)")
    ev.add_argument("--max-samples", type=int, default=0, help="random subset of views (0: all)")
    ev.add_argument("--seed", type=int, default=0, help="seed of the --max-samples subset")
    ev.add_argument("--threads", type=int, default=1)
    ev.add_argument("--no-progress", action="store_true")
    ev.set_defaults(func=_eval)

    cl = subparsers.add_parser("classify", help="emotion and view group of the walk in a file")
    cl.add_argument("path", type=Path,
                    help="a BVH file, an Emotion-Gait features .h5 file or a (T, 16, 3) .npy")
    cl.add_argument("--json", action="store_true", help="print the result as JSON")
    cl.add_argument("--model", default="lstm_v1",
                    help="model folder, or a shipped name (fast, lstm, full, fast_v1, lstm_v1, lstm_v2, fast_v0); "
                         "default lstm_v1, the shipped model that reads real walks best (docs/proxemo.md)")
    cl.add_argument("--camera-yaw", type=float, default=0.0,
                    help="degrees from the walker's heading, counter-clockwise (0: in front, 180: behind)")
    cl.add_argument("--camera-distance", type=float, default=3.0, help="metres")
    cl.add_argument("--stride", type=int, default=10, help="frames between window starts")
    cl.add_argument("--key", default=None, help="gait key in an .h5 file (default: the first)")
    cl.add_argument("--up", default="y", choices=("y", "z"), help="up axis of .h5 / .npy files")
    cl.add_argument("--fps", type=float, default=30.0, help="frame rate of .h5 / .npy files")
    cl.add_argument("--start-frame", type=int, default=0, help="file frames to drop at the start")
    cl.add_argument("--keep-start", action="store_true",
                    help="keep leading frames that jump to the walk (dropped by default: mocap reference poses)")
    cl.set_defaults(func=_classify)


def _augment_config(camera: bool, convention: float = 0.0) -> dict:
    import dataclasses

    from proxemo_sim.proxemo.config import AugmentConfig

    base = dataclasses.replace(AugmentConfig(), convention=float(convention))  # checked there
    if camera:
        base = dataclasses.replace(base, camera_noise=True, dropout_max=0.1, occlusion_prob=0.3)
    return dataclasses.asdict(base)


def _train(args: argparse.Namespace) -> int:
    from proxemo_sim.proxemo.train import TrainConfig, train

    cfg = TrainConfig(
        model=args.model, data=str(args.data), out=str(args.out), n_groups=args.n_groups, seed=args.seed,
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, beta1=args.beta1, beta2=args.beta2,
        weight_decay=args.weight_decay, grad_clip=args.grad_clip,
        input=args.input or "", lr_decay=args.lr_decay, decay_every=args.decay_every,
        samples_per_epoch=args.samples_per_epoch, split=tuple(args.split), train_angles=args.train_angles,
        test_angles=args.test_angles, train_distances=args.train_distances,
        test_distances=args.test_distances,
        augment=not args.no_augment, val_samples=args.val_samples, checkpoint_every=args.checkpoint_every,
        augment_config=_augment_config(args.camera_augment, args.convention_augment), model_kwargs=args.model_kwargs,
        loop_data=str(args.loop_data or ""), loop_share=args.loop_share,
        loop_val_data=str(args.loop_val_data or ""),
        time_limit_min=args.time_limit_min, threads=args.threads, precision=args.precision,
        device=args.device, init_from=str(args.init_from or ""),
        label_order=tuple(s.strip().lower() for s in args.label_order.split(",")),
    )
    result = train(cfg, resume=args.resume, progress=not args.no_progress)
    print(f"{result['stopped']}: {result['global_step']} steps, {result['samples_seen']} samples, "
          f"{result['train_seconds']:.0f} s; model in {args.out}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    import torch

    from proxemo_sim.proxemo.classifier import resolve_model_dir
    from proxemo_sim.proxemo.evaluate import evaluate, write_report

    if args.threads < 1:
        raise ValueError(f"--threads must be at least 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    figures, _ = evaluate(resolve_model_dir(args.model), args.data, split=args.split,
                          max_samples=args.max_samples, seed=args.seed, angles=args.angles,
                          distances=args.distances, progress=not args.no_progress)
    write_report(figures, args.json, args.png)
    print(f"{figures['model']}: mean accuracy {figures['mean_accuracy']:.4f}, "
          f"mean F1 {figures['mean_f1']:.4f}, "
          f"emotion {figures['emotion_accuracy']:.4f}, view group {figures['view_group_accuracy']:.4f} "
          f"({figures['n_samples']} views); wrote {args.json}")
    return 0


def _classify(args: argparse.Namespace) -> int:
    from proxemo_sim.proxemo.classifier import load_classifier
    from proxemo_sim.proxemo.classify import classify_walk, load_walk

    walk = load_walk(args.path, key=args.key, up=args.up, fps=args.fps, start_frame=args.start_frame,
                     trim_start=not args.keep_start)
    classifier = load_classifier(args.model)
    result = classify_walk(classifier, walk, args.camera_yaw, args.camera_distance, args.stride)
    if args.json:
        print(json.dumps(result))
        return 0
    probs = ", ".join(f"{k} {v:.2f}" for k, v in result["emotion_probs"].items())
    print(f"{walk.source}: {result['emotion']} ({probs}); view group {result['view_group']}; "
          f"{len(result['windows'])} windows, model {classifier.name}")
    return 0
