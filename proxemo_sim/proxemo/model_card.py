"""Model cards written from measured figures (``proxemo-sim model-card``).

A card's tables come from the JSON files that ``eval-proxemo`` and ``eval-perception`` wrote, and its
data and training sections from the model folder's ``config.json``; nothing in it is typed by hand,
so ``scripts/reproduce_proxemo.sh`` can rebuild every figure from scratch and the card with it.
"""

from __future__ import annotations

import json
from pathlib import Path

from proxemo_sim.files import atomic_write_text, read_json

_TITLES = {"fast": "real-time variant (FastProxEmoNet)", "lstm": "vanilla LSTM baseline (GaitLSTM)",
           "full": "ProxEmo network as released (ProxEmoNet)"}
_OFFLINE_ROWS = (("mean_accuracy", "mean accuracy (16 cells, paper's metric)"),
                 ("mean_f1", "mean F1 (16 cells)"), ("emotion_accuracy", "emotion accuracy"),
                 ("view_group_accuracy", "view-group accuracy"),
                 ("single_view_accuracy", "single-view accuracy (facing the camera, group 1)"))


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * float(x):.1f}"


def _ci(rate: dict) -> str:
    return f"{_pct(rate['accuracy'])} [{_pct(rate['ci95'][0])}, {_pct(rate['ci95'][1])}]"


def _over_episodes(rows: dict) -> bool:
    """Whether the in-loop figures carry intervals over episodes (eval-perception from session 6)."""
    return all("ci95_episodes" in r["emotion"] for r in rows.values())


def _ci_episodes(rate: dict) -> str:
    """The rate with its bootstrap interval over episodes where the figures have one (eval-perception from
    session 6), else its Wilson interval over windows."""
    low, high = rate.get("ci95_episodes") or rate["ci95"]
    return f"{_pct(rate['accuracy'])} [{_pct(low)}, {_pct(high)}]"


def offline_section(title: str, figures: dict) -> list[str]:
    lines = [f"### {title}", "",
             f"Data `{figures['data']}` (gaits fingerprint `{figures.get('data_sha256')}`), split "
             f"`{figures['split']}`, {figures['n_samples']} views of {figures['n_gaits']} gaits"
             + (f" (random subset, seed {figures['sample_seed']})" if figures.get("max_samples") else "") + ".", "",
             "| metric | % |", "|---|---|"]
    for key, name in _OFFLINE_ROWS:
        if key in figures:
            lines.append(f"| {name} | {_pct(figures[key])} |")
    return [*lines, ""]


def loop_section(result: dict, classifier: str, baseline: str | None = None) -> list[str]:
    rows = result["classifiers"].get(classifier)
    if rows is None:
        raise ValueError(f"the in-loop figures hold no classifier {classifier!r} (they hold "
                         f"{sorted(result['classifiers'])})")
    crowd = result.get("num_pedestrians") or "the scenario's"
    lines = ["### In the loop", "",
             f"`proxemo-sim eval-perception --env {result['env']}` with {crowd} pedestrians, "
             f"{result['episodes']} episodes from seed {result['seed']} (seeds not used in training), "
             f"robot: {result['policy']}. One sample per ready track and classifier run; "
             + ("95% bootstrap intervals over episodes (windows of one person are correlated, so intervals over "
                "windows would be too narrow). " if _over_episodes(rows) else
                "95% Wilson intervals over windows (windows of one person are correlated: intervals over people "
                "would be wider). ") +
             "*Window*: each window alone; *track*: the track's evidence so far, what perception reports from v2 "
             "(`emotion_fusion`); *with the walk*: the view marginal times the tracked walking direction's "
             "likelihood, what perception reports from v3 (`view_fusion`).", "",
             "| camera | windows | emotion %, window | emotion %, track | view group % | view group %, with the walk |",
             "|---|---|---|---|---|---|"]
    for variant, r in rows.items():
        motion = _ci_episodes(r["view_group_motion"]) if "view_group_motion" in r else "-"
        lines.append(f"| {variant} | {r['emotion']['n']} | {_ci_episodes(r['emotion'])} | "
                     f"{_ci_episodes(r['emotion_track'])} | {_ci_episodes(r['view_group'])} | {motion} |")
    old = result["classifiers"].get(baseline) if baseline else None
    if old is not None and "camera" in old:
        cam = old["camera"]
        motion = f", with the walk {_ci_episodes(cam['view_group_motion'])}" if "view_group_motion" in cam else ""
        lines += ["", f"The previous weights (`{baseline}`) on the same windows of the robot's camera: emotion "
                      f"{_ci_episodes(cam['emotion'])} (track {_ci_episodes(cam['emotion_track'])}), view group "
                      f"{_ci_episodes(cam['view_group'])}{motion}."]
    camera = rows.get("camera")
    if camera is not None:
        lines += ["", "The robot's camera (`camera`) by distance and by true view group (Wilson intervals over "
                      "windows):", "",
                  "| | windows | emotion % | view group % |", "|---|---|---|---|"]
        for label, r in camera["by_distance"].items():
            lines.append(f"| {label} | {r['emotion']['n']} | {_ci(r['emotion'])} | {_ci(r['view_group'])} |")
        for label, r in camera["by_view_group"].items():
            lines.append(f"| view group {label} | {r['emotion']['n']} | {_ci(r['emotion'])} | "
                         f"{_ci(r['view_group'])} |")
    return [*lines, ""]


def real_walks(model: str, files: list[str | Path], yaws: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)) -> dict:
    """``classify`` on real (neutral) walks from several camera yaws: how many views are read neutral and
    get the view group right. Walks shorter than a window are skipped."""
    from proxemo_sim.gait.views import view_group

    from .classifier import load_classifier
    from .classify import classify_walk, load_walk

    clf = load_classifier(model)
    counts: dict[str, int] = {}
    views = right = 0
    for path in files:
        try:
            walk = load_walk(Path(path))
            results = [classify_walk(clf, walk, camera_yaw_deg=yaw) for yaw in yaws]
        except ValueError:  # shorter than one window
            continue
        for yaw, result in zip(yaws, results, strict=True):
            counts[result["emotion"]] = counts.get(result["emotion"], 0) + 1
            right += int(result["view_group"] == int(view_group(-yaw)) + 1)  # a camera at +yaw sees angle -yaw
            views += 1
    return {"views": views, "emotions": counts, "view_group_right": right}


def real_walks_section(result: dict) -> list[str]:
    n = result["views"]
    if not n:
        return []
    neutral = result["emotions"].get("neutral", 0)
    return ["### Real motion capture (a sanity check, not a benchmark)", "",
            f"The CMU neutral walks of `shared/data/mocap/` that hold a full window, seen by `classify` from camera "
            f"yaws 0, 90, 180 and 270 deg ({n} views): read neutral in {neutral} of {n} "
            f"({', '.join(f'{k} {v}' for k, v in sorted(result['emotions'].items()))}); view group right in "
            f"{result['view_group_right']} of {n}. Four people walking neutrally say nothing about happy, sad or "
            "angry.", ""]


def write_card(model_dir: str | Path, name: str, offline: list[tuple[str, str]], loop: str | None,
               reproduce: str, notes: str = "", classifier: str | None = None, baseline: str | None = None,
               walks: dict | None = None) -> Path:
    """MODEL_CARD.md in ``model_dir``: ``offline`` is a list of (title, eval-proxemo JSON), ``loop`` an
    eval-perception JSON (or None) in which the model is named ``classifier`` (default ``name``) and the
    weights it replaces ``baseline``; ``reproduce`` the command that rebuilds it all."""
    model_dir = Path(model_dir)
    config = read_json(model_dir / "config.json")
    train = config.get("train", {})
    kind = config["model"]
    augment = train.get("augment_config", {})
    camera_aug = bool(augment.get("camera_noise") or augment.get("dropout_max") or augment.get("occlusion_prob"))
    title = _TITLES.get(kind, kind)
    if kind == "full" and config.get("input", "minmax") != "minmax":
        title = f"ProxEmo network (ProxEmoNet), reading `{config['input']}` joints instead of the released image"
    lines = [f"# proxemo {name}: {title}", "",
             f"Parameters: {config.get('n_parameters', 'n/a'):,}"
             + (f" (model arguments {json.dumps(config['model_kwargs'], sort_keys=True)})"
                if config.get("model_kwargs") else "")
             + ". Input: 75-frame, 16-joint camera-frame windows "
             f"(x right, y up, z forward), read as `{config.get('input')}`; output: softmax over 4 emotions "
             "(happy, sad, angry, neutral) x 4 view groups. "
             f"Load with `proxemo_sim.proxemo.load_classifier(\"{name}\")`.", "",
             "## Data", "",
             f"- Synthetic gaits: `{train.get('data')}`, gaits fingerprint "
             f"`{config.get('data_sha256', 'not recorded')}`, "
             f"made by the generator with source fingerprint `{config.get('generator', 'not recorded')}` "
             "(`proxemo_sim.gait.dataset.generator_fingerprint`). Split by gait identity (seed "
             f"{train.get('seed')}, fractions {train.get('split')}); keys in split.json.",
             ]
    if train.get("loop_data"):
        lines.append(f"- Windows of the robot's camera: `{train['loop_data']}` (`proxemo-sim harvest-windows`), "
                     f"{100 * train.get('loop_share', 0):.0f}% of each batch, drawn with the four emotions equally "
                     "likely; labels are the tracked person's emotion and view group at the classifier run.")
    convention = float(augment.get("convention", 0.0)) if train.get("augment", True) else 0.0
    lines += ["- Augmentation: speed / frame-rate jitter, bone lengths, camera tilt, joint offsets and noise"
              + ("; the camera's keypoint and depth noise at 1-8 m, joint misses and hidden body parts, filled "
                 "as in the loop" if camera_aug else "")
              + (f"; other skeletons' joint placements (spine, neck, head, hips, shoulders; amount {convention:g}, "
                 "`augment.shift_conventions`)" if convention > 0 else "") + ".", "",
              "## Training", "",
              f"Adam, lr {train.get('lr')}, batch {train.get('batch_size')}, {100 * train.get('lr_decay', 0):.0f}% lr "
              f"decay every {train.get('decay_every')} epochs of {train.get('samples_per_epoch')} views, grad clip "
              f"{train.get('grad_clip')}. Stopped ({config.get('stopped')}) after {config.get('global_step'):,} steps "
              f"({config.get('samples_seen'):,} samples, {config.get('train_seconds', 0) / 60:.1f} min of compute; "
              f"{config.get('machine')}; {config.get('device', 'cpu')}, {config.get('precision', 'fp32')}). "
              f"git {config.get('git_revision')}.", "",
              "## Figures", ""]
    for title, path in offline:
        lines += offline_section(title, read_json(path))
    if loop:
        lines += loop_section(read_json(loop), classifier or name, baseline)
    if walks:
        lines += real_walks_section(walks)
    lines += ["## Reproduce", "", f"`{reproduce}` rebuilds the data, the weights and every table of this card.", ""]
    if notes:
        lines += ["## Limits", "", notes, ""]
    out = model_dir / "MODEL_CARD.md"
    atomic_write_text(out, "\n".join(lines))
    return out
