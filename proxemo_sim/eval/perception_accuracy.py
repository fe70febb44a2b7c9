"""How well the classifier reads people *in the loop*: ``proxemo-sim eval-perception``.

Offline figures (``eval-proxemo``) score clean synthetic views. In an episode the classifier sees
what the mast camera and the tracker deliver: a limited field of view and range, occlusion by
walls and other people, keypoint and depth noise that grows with distance, random misses filled by
interpolation, windows with missing frames. This module measures the classifier on those windows.

One run drives an environment (the robot standing still, or any policy ``proxemo-sim eval``
knows) and attaches several **camera variants** to the same world: each is a
:class:`~proxemo_sim.perception.pipeline.Perception` of its own (its own camera settings, tracker and
noise generator) fed the same pedestrian frames, so every variant sees the same walkers at the same
moments. ``perfect`` sees every joint exactly; each of the next variants adds one imperfection of
the real camera alone; ``camera`` is the environment's camera with everything on. At every
classifier run of a variant (every ``period`` s) each ready track's window goes to every
classifier asked for; a window's truth is the emotion of the person the track follows and their
view group seen from the camera at that moment.

Figures are accuracies over classified windows with 95% Wilson intervals, overall, by distance
(camera to person) and by true view group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from proxemo_sim.gait.skeleton import EMOTIONS
from proxemo_sim.perception.tracking import TrackerConfig
from proxemo_sim.sensors.camera import CameraConfig

DISTANCE_BINS = (0.0, 2.0, 4.0, 6.0, math.inf)  # m, camera to the person's centre


def _perfect() -> CameraConfig:
    """Every joint of everyone in front of the camera, exactly: no noise, misses, occlusion or range limit."""
    return CameraConfig(pixel_noise=0.0, subpixel_rms=0.0, depth_noise_floor=0.0, joint_dropout=0.0,
                        occlusion=False, view_limits=False)


def camera_variants(tracker: TrackerConfig | None = None) -> dict[str, tuple[CameraConfig, TrackerConfig, str]]:
    """name -> (camera, tracker, window frame). The first is the perfect camera, the middle ones add one
    imperfection each, ``camera`` is the environment's; the last two add what the environment's does not.
    ``tracker``: the environment's tracker settings (re-identification), which every variant keeps."""
    real, perfect = CameraConfig(), _perfect()
    tracker = tracker or TrackerConfig()
    return {
        "perfect": (perfect, tracker, "centred"),
        "field_of_view": (replace(perfect, view_limits=True), tracker, "centred"),
        "occlusion": (replace(perfect, occlusion=True), tracker, "centred"),
        "joint_dropout": (replace(perfect, joint_dropout=real.joint_dropout), tracker, "centred"),
        "pixel_noise": (replace(perfect, pixel_noise=real.pixel_noise), tracker, "centred"),
        "depth_noise": (replace(perfect, subpixel_rms=real.subpixel_rms,
                                depth_noise_floor=real.depth_noise_floor), tracker, "centred"),
        "camera": (real, tracker, "centred"),
        "camera_raw_frame": (real, tracker, "camera"),
        "camera_tracker_errors": (real, replace(tracker, drop_prob=0.002, id_switch_prob=0.01), "centred"),
    }


VARIANTS = tuple(camera_variants())


class _Recorder:
    """Stands in for the classifier inside a variant's Perception: the windows are scored afterwards by
    every classifier at once."""

    window = 75

    def predict_proba(self, joints: np.ndarray) -> np.ndarray:
        return np.full((len(joints), len(EMOTIONS), 4), 1.0 / (4 * len(EMOTIONS)))


@dataclass
class LoopRecords:
    """One row per classified window and variant."""

    variant: list[str]
    classifier: list[str]
    episode: list[int]
    time: list[float]
    true_emotion: list[int]
    true_view: list[int]
    distance: list[float]
    missing: list[float]  # share of the window's joint values that were missing (NaN)
    pred_emotion: list[int]  # this window's prediction
    pred_view: list[int]
    track_emotion: list[int]  # the track's emotion over every window so far (perception's "track" fusion)
    motion_view: list[int]  # the view marginal times the tracked motion's likelihood (perception's "motion")

    @classmethod
    def empty(cls) -> LoopRecords:
        return cls(*([] for _ in range(12)))

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns as arrays, typed even when empty (names str, measures float, the rest int)."""
        kinds = {"variant": str, "classifier": str, "time": float, "distance": float, "missing": float}
        return {k: np.asarray(v, dtype=kinds.get(k, np.int64)) for k, v in self.__dict__.items()}


def collect(env_id: str, episodes: int, seed: int = 0, classifiers: tuple[str, ...] = ("fast",),
            variants: tuple[str, ...] = VARIANTS, policy: str = "stand", max_steps: int | None = None,
            env_kwargs: dict | None = None, progress: bool = False) -> LoopRecords:
    """Drive ``episodes`` seeded episodes (seeds ``seed .. seed + episodes - 1``) and score every
    classifier on every variant's windows. ``policy``: ``stand`` (zero action) or a policy name or agent
    folder of ``proxemo-sim eval``; ``max_steps`` caps each episode (default: the registry's limit).
    ``classifiers``: shipped names or model folders."""
    from proxemo_sim.perception.pipeline import fuse_emotion
    from proxemo_sim.perception.tracking import Track
    from proxemo_sim.proxemo.classifier import load_classifier

    models = {name: load_classifier(name) for name in classifiers}
    records = LoopRecords.empty()
    evidence: dict[tuple, Track] = {}  # (variant, classifier, episode, track id) -> the fusion's state

    def score(variant: str, episode: int, now: float, windows: np.ndarray, truth: dict) -> None:
        for cname, model in models.items():
            probs = model.predict_proba(windows)
            pred_e = probs.sum(axis=2).argmax(axis=1)
            pred_v = probs.sum(axis=1).argmax(axis=1)
            records.motion_view.extend((probs.sum(axis=1) * truth["motion_view"]).argmax(axis=1).tolist())
            fused = []
            for p, track_id in zip(probs, truth["track"].tolist(), strict=True):
                state = evidence.setdefault((variant, cname, episode, track_id), Track(track_id, -1, np.zeros(0)))
                fused.append(int(fuse_emotion(state, p).sum(axis=1).argmax()))
            records.track_emotion.extend(fused)
            k = len(windows)
            records.variant.extend([variant] * k)
            records.classifier.extend([cname] * k)
            records.episode.extend([episode] * k)
            records.time.extend([now] * k)
            records.true_emotion.extend(truth["emotion"].tolist())
            records.true_view.extend(truth["view_group"].tolist())
            records.distance.extend(truth["distance"].tolist())
            records.missing.extend(truth["missing"].tolist())
            records.pred_emotion.extend(pred_e.tolist())
            records.pred_view.extend(pred_v.tolist())

    drive(env_id, episodes, score, seed=seed, variants=variants, policy=policy, max_steps=max_steps,
          env_kwargs=env_kwargs, progress=progress)
    return records


def drive(env_id: str, episodes: int, on_run, seed: int = 0, variants: tuple[str, ...] = VARIANTS,
          policy: str = "stand", max_steps: int | None = None, env_kwargs: dict | None = None,
          progress: bool = False) -> None:
    """Run the episodes with every variant attached; call ``on_run(variant, episode, time, windows,
    truth)`` at each classifier run of a variant that had ready tracks (``truth``: arrays ``emotion``,
    ``view_group``, ``distance`` and ``missing``, one entry per window)."""
    import gymnasium as gym

    import proxemo_sim  # noqa: F401  (registers the environments)
    from proxemo_sim.eval.runner import load_policy
    from proxemo_sim.perception.pipeline import Perception, PerceptionConfig

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown camera variant(s) {unknown}; expected names from {list(VARIANTS)}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if policy == "stand":
        agent, needed = None, {}
    else:
        agent, needed = load_policy(policy, env_id)
    kwargs = {**needed, **(env_kwargs or {}), "perception": True}
    if "pedestrians" not in kwargs.get("observations", ()):
        # Nothing reads the env's own classifier (the variants score their windows afterwards): spare its cost.
        # A policy that reads the pedestrians table keeps the version's classifier (or the one it asked for).
        kwargs.setdefault("classifier", "none")
    env = gym.make(env_id, **kwargs)
    try:
        base = env.unwrapped
        table = camera_variants(base.perception.config.tracker)
        world = base.world
        limit = max_steps or (env.spec.max_episode_steps if env.spec else None) or 600
        from tqdm import tqdm

        bar = tqdm(total=episodes * limit, desc="eval-perception", unit="step", disable=not progress)
        for ep in range(episodes):
            obs, _ = env.reset(seed=seed + ep)
            probes = {}
            for name in variants:
                k = VARIANTS.index(name)  # each variant's noise is its own, whichever others run beside it
                camera, tracker, frame = table[name]
                cfg = PerceptionConfig(classifier="recorder", camera=camera, tracker=tracker, window_frame=frame,
                                       period=base.perception.config.period, max_tracks=64)
                probes[name] = (Perception(world, cfg, classifier=_Recorder(), lidar=base.lidar),
                                np.random.default_rng([seed + ep, k, 7919]))
            state, start = None, True
            for _step in range(limit):
                if agent is None:
                    action = np.zeros(2, dtype=np.float32)
                else:
                    action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
                start = False
                obs, _, terminated, truncated, _ = env.step(action)
                bar.update(1)
                _observe(world, base.lidar, probes, ep, on_run)
                if terminated or truncated:
                    break
        bar.close()
    finally:
        env.close()


def _observe(world, lidar, probes: dict, episode: int, on_run) -> None:
    """Feed this step's frames to every variant and hand on the windows of those that classified."""
    scan = lidar.scan(world.data, None)
    now = float(world.data.time)
    truth_view = None
    emotions = np.asarray(world.pedestrians.emotions)
    positions = np.asarray(world.pedestrian_positions())
    for name, (perception, rng) in probes.items():
        perception.camera_frames(world.data, world.joint_frames, rng, world.frame_times)
        perception.update(scan, now)
        run = perception.last_run
        if run is None:
            continue
        if truth_view is None:
            truth_view = perception.true_view_groups()
            cam_xy = world.data.cam_xpos[perception.camera.camera, :2].copy()
        people = np.array([t.true_index for t in run.tracks])
        truth = {"emotion": emotions[people].astype(np.int64), "view_group": truth_view[people],
                 "track": np.array([t.track_id for t in run.tracks], dtype=np.int64),
                 "distance": np.linalg.norm(positions[people, :2] - cam_xy, axis=1),
                 "missing": np.isnan(run.windows).mean(axis=(1, 2, 3)),
                 "motion_view": run.motion_views if run.motion_views is not None
                 else perception.motion_views(list(run.tracks), run.probs.shape[2])}
        on_run(name, episode, now, run.windows, truth)


def _rate(hits: np.ndarray, episodes: np.ndarray | None = None) -> dict:
    """Accuracy with a 95% Wilson interval over windows and, given each window's episode, a 95% bootstrap
    interval over episodes (windows of one person and episode are far from independent: this one is the
    honest one)."""
    from proxemo_sim.eval.metrics import wilson_interval

    n = int(hits.size)
    k = int(hits.sum())
    low, high = wilson_interval(k, n) if n else (float("nan"), float("nan"))
    out = {"accuracy": k / n if n else float("nan"), "ci95": [low, high], "n": n}
    if episodes is not None:
        out["ci95_episodes"] = _episode_bootstrap(hits, episodes)
    return out


def _episode_bootstrap(hits: np.ndarray, episodes: np.ndarray, draws: int = 2000) -> list[float]:
    """2.5th and 97.5th percentiles of the accuracy over episodes resampled with replacement (seeded)."""
    ids = np.unique(episodes)
    if ids.size < 2:
        return [float("nan"), float("nan")]
    k = np.array([hits[episodes == e].sum() for e in ids], dtype=float)
    n = np.array([(episodes == e).sum() for e in ids], dtype=float)
    pick = np.random.default_rng(0).integers(0, ids.size, (draws, ids.size))
    rates = k[pick].sum(axis=1) / np.maximum(n[pick].sum(axis=1), 1.0)
    return [float(np.percentile(rates, 2.5)), float(np.percentile(rates, 97.5))]


def summarise(records: LoopRecords, classifiers: tuple[str, ...] = (), variants: tuple[str, ...] = ()) -> dict:
    """{classifier: {variant: {emotion, view_group, by_distance, by_view_group, emotion_confusion}}}, for
    the classifiers and variants in the records plus those named (with n = 0 where nothing was classified)."""
    a = records.arrays()
    out: dict = {}
    for cname in dict.fromkeys([*classifiers, *records.classifier]):
        out[cname] = {}
        for variant in dict.fromkeys([*variants, *records.variant]):
            m = (a["classifier"] == cname) & (a["variant"] == variant)
            emo_hit = a["pred_emotion"][m] == a["true_emotion"][m]
            track_hit = a["track_emotion"][m] == a["true_emotion"][m]
            view_hit = a["pred_view"][m] == a["true_view"][m]
            motion_hit = a["motion_view"][m] == a["true_view"][m]
            dist, view = a["distance"][m], a["true_view"][m]
            by_distance = {}
            for lo, hi in zip(DISTANCE_BINS[:-1], DISTANCE_BINS[1:], strict=True):
                sel = (dist >= lo) & (dist < hi)
                label = f"{lo:g}-{hi:g} m" if math.isfinite(hi) else f">={lo:g} m"
                by_distance[label] = {"emotion": _rate(emo_hit[sel]), "emotion_track": _rate(track_hit[sel]),
                                      "view_group": _rate(view_hit[sel]), "view_group_motion": _rate(motion_hit[sel])}
            by_view = {str(g + 1): {"emotion": _rate(emo_hit[view == g]), "emotion_track": _rate(track_hit[view == g]),
                                    "view_group": _rate(view_hit[view == g]),
                                    "view_group_motion": _rate(motion_hit[view == g])} for g in range(4)}
            conf = np.zeros((len(EMOTIONS), len(EMOTIONS)), dtype=int)
            if m.any():
                np.add.at(conf, (a["true_emotion"][m], a["pred_emotion"][m]), 1)
            ep = a["episode"][m]
            out[cname][variant] = {"emotion": _rate(emo_hit, ep), "emotion_track": _rate(track_hit, ep),
                                   "view_group": _rate(view_hit, ep), "view_group_motion": _rate(motion_hit, ep),
                                   "mean_missing": float(a["missing"][m].mean()) if m.any() else float("nan"),
                                   "by_distance": by_distance, "by_view_group": by_view,
                                   "emotion_confusion": conf.tolist()}
    return out


def format_table(summary: dict) -> str:
    """Plain-text table: one row per classifier and variant."""
    def cell(rate: dict) -> str:
        low, high = rate.get("ci95_episodes", rate["ci95"])
        return f"{100 * rate['accuracy']:5.1f} [{100 * low:4.1f}, {100 * high:4.1f}]"

    lines = ["emotion: each window alone; track: the track's evidence so far (what v2's perception reports); "
             "view +motion: with the tracked walking direction (v3); [95% interval over episodes, bootstrap]",
             f"{'classifier':<16} {'camera variant':<22} {'windows':>7}  {'emotion % [95% CI]':<19} "
             f"{'track emotion %':<19} {'view group %':<19} {'view +motion %':<19} {'missing %':>9}"]
    for cname, rows in summary.items():
        for variant, r in rows.items():
            lines.append(f"{cname[-16:]:<16} {variant:<22} {r['emotion']['n']:>7}  {cell(r['emotion'])}  "
                         f"{cell(r['emotion_track'])}  {cell(r['view_group'])}  {cell(r['view_group_motion'])}  "
                         f"{100 * r['mean_missing']:8.1f}")
    return "\n".join(lines)


def harvest_many(env_ids: list[str], episodes: int, seed: int, policies: tuple[str, ...] = ("stand",),
                 num_pedestrians: int | None = None, progress: bool = False) -> dict[str, np.ndarray]:
    """:func:`harvest` over several environments and policies; episode seeds are ``seed + i`` for the
    i-th (environment, policy, episode) in that order, so no two runs share a seed."""
    parts, k = [], 0
    for env_id in env_ids:
        for policy in policies:
            kwargs = {} if num_pedestrians is None else {"num_pedestrians": num_pedestrians}
            chunk = _harvest_with(env_id, episodes, seed + k * episodes, policy, kwargs, progress)
            chunk["env"] = np.full(len(chunk["emotion"]), env_ids.index(env_id), dtype=np.int64)
            parts.append(chunk)
            k += 1
    out = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    out["env_ids"] = np.array(env_ids)
    return out


def _harvest_with(env_id, episodes, seed, policy, env_kwargs, progress):
    keys = ("windows", "emotion", "view_group", "distance", "missing", "track", "episode")
    parts: dict[str, list] = {k: [] for k in keys}

    def keep(_variant, episode, _now, windows, truth):
        parts["windows"].append(windows.astype(np.float16))
        for key in ("emotion", "view_group", "distance", "missing", "track"):
            parts[key].append(truth[key])
        parts["episode"].append(np.full(len(windows), seed + episode, dtype=np.int64))

    drive(env_id, episodes, keep, seed=seed, variants=("camera",), policy=policy, env_kwargs=env_kwargs,
          progress=progress)
    if not parts["windows"]:
        return {"windows": np.zeros((0, 75, 16, 3), np.float16),
                **{k: np.zeros(0, np.float64 if k in ("distance", "missing") else np.int64) for k in keys[1:]}}
    return {k: np.concatenate(v) for k, v in parts.items()}


def harvest_training_mix(episodes: int, seed: int, progress: bool = False, version: str | None = None
                         ) -> dict[str, np.ndarray]:
    """The classifiers' loop data: every scenario of ``version`` (default: the newest), the robot standing and
    driving straight to its goal (``greedy``), ``episodes`` episodes each, plus SocialNav with 10 pedestrians."""
    from proxemo_sim.envs.registration import LATEST_VERSION, latest_ids

    ids = latest_ids(version or LATEST_VERSION)
    mix = harvest_many(ids, episodes, seed, policies=("stand", "greedy"), progress=progress)
    crowded = harvest_many(ids[:1], episodes, seed + 100_000, policies=("stand", "greedy"), num_pedestrians=10,
                           progress=progress)
    crowded["env"][:] = len(ids)
    out = {k: np.concatenate([mix[k], crowded[k]]) for k in mix if k != "env_ids"}
    out["env_ids"] = np.array([*ids, f"{ids[0]} (10 pedestrians)"])
    return out
