"""``proxemo-sim report``: every policy on every scenario, as a Markdown table and plots.

Each (policy, scenario) pair is one ``evaluate`` run over the same seeds (episode i resets with
seed ``seed + i``), so the policies meet the same starts, goals and crowds. Finished pairs are
kept in ``<out>/runs/`` as they complete, and a pair's finished episodes in a journal beside it as they end;
``--resume`` skips the pairs whose seeds and episode count match and the journalled episodes, so a long report
survives an interruption. A folder that holds a report needs ``--resume`` or ``--overwrite``. The report
itself (``README.md``, the PNGs, ``results.json`` and its provenance record) is written at the end.
"""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path

# The scripted planners and the shipped lidar agents: ppo_mixed_cautious and ppo_mixed_history (trained on Mixed-v5
# with earlier scans, behind a safety shield; the first slowed near moving points in training) and ppo_socialnav_v1
# (v1's SocialNav, the reference for comfort intrusions). The v0 agents were trained on v0's physics and features.
DEFAULT_POLICIES = ("dwa", "dwa-fixed", "dwa-fixed-1m", "dwa-facing", "dwa-proxemo", "dwa-oracle", "ppo_mixed_cautious",
                    "ppo_mixed_history", "ppo_socialnav_v1")
# (key, column title, format): the table's columns, from the metrics of eval.metrics.
COLUMNS = (
    ("success_rate", "success", "{:.2f}"),
    ("collision_rate", "collision", "{:.2f}"),
    ("collision_robot_rate", "robot-caused", "{:.2f}"),
    ("collision_pedestrian_rate", "person-caused", "{:.2f}"),
    ("timeout_rate", "timeout", "{:.2f}"),
    ("nav_time", "nav time (s)", "{:.1f}"),
    ("path_length", "path (m)", "{:.1f}"),
    ("min_clearance", "min clearance (m)", "{:.2f}"),
    ("danger_rate", "danger", "{:.3f}"),
    ("personal_space_compliance", "personal space", "{:.2f}"),
    ("comfort_intrusion_rate", "comfort intrusion", "{:.3f}"),
    ("jerk", "jerk (m/s^3)", "{:.1f}"),
)
PLOTS = (("success_rate", "success rate"), ("min_clearance", "minimum clearance (m)"),
         ("comfort_intrusion_rate", "comfort-space intrusion rate"))
# The trade-off a comfort model makes: intrusions into the people's true comfort spaces against time to the goal.
TRADEOFF = ("tradeoff", "comfort intrusions against navigation time")


def policy_label(spec: str) -> str:
    """A short name for a policy: the scripted name, or the agent folder's name."""
    return Path(spec).name


def _pair_file(out: Path, env_id: str, label: str) -> Path:
    return out / "runs" / f"{env_id.split('/')[-1]}__{label}.json"


def run_report(policies: list[str], envs: list[str], episodes: int, seed: int, out: Path, engine: str = "local",
               workers: int | None = None, resume: bool = False, progress: bool = True,
               overwrite: bool = False) -> dict:
    import gymnasium as gym

    import proxemo_sim  # noqa: F401  (registers the environments)
    from proxemo_sim.eval.runner import SCRIPTED, agent_folder, evaluate
    from proxemo_sim.files import atomic_write_text

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"--episodes must be a positive integer, got {episodes!r}")
    for spec in policies:
        if spec not in SCRIPTED and agent_folder(spec) is None:
            raise ValueError(f"policy {spec!r} is neither a scripted policy ({', '.join(SCRIPTED)}) nor an agent "
                             "folder; train one with proxemo-sim train-rl or leave it out with --policies")
    for env_id in envs:
        if env_id not in gym.registry:
            known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
            raise ValueError(f"unknown environment {env_id!r}; expected one of {known}")
    # What a policy's name does not say: dwa-fixed's radius is the scene's measured population mean. Looked up
    # before any episode runs (a scene without a measured radius fails here), kept in each pair's file, and a
    # kept pair is reused only where it matches.
    settings = {(spec, env_id): _policy_settings(spec, env_id) for spec in policies for env_id in envs}
    labels = [policy_label(p) for p in policies]
    if len(set(labels)) != len(labels):
        raise ValueError(f"two policies share the name {labels!r}; rename an agent folder")
    out = Path(out)
    if resume and overwrite:
        raise ValueError("--resume keeps what a folder holds and --overwrite runs it again: pass one of them")
    kept = sorted((out / "runs").glob("*.json*")) if (out / "runs").is_dir() else []
    if (kept or (out / "README.md").exists()) and not (resume or overwrite):
        raise ValueError(f"{out} already holds a report ({len(kept)} finished pairs and journals in "
                         f"{out / 'runs'}); pass --resume to keep them, --overwrite to run everything again, or "
                         "choose another --out")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, dict]] = {}
    for env_id in envs:
        results[env_id] = {}
        for spec, label in zip(policies, labels, strict=True):
            file = _pair_file(out, env_id, label)
            summary = None
            if resume and file.is_file():
                try:
                    kept = json.loads(file.read_text())
                    if (kept.get("episodes") == episodes and kept.get("seed") == seed and kept.get("policy") == spec
                            and kept.get("policy_settings", {}) == settings[spec, env_id]):
                        summary = kept
                except (OSError, json.JSONDecodeError):
                    summary = None
            if summary is None:
                # Finished episodes of the pair go to a journal as they end: --resume keeps them too.
                journal = file.with_name(file.name + ".episodes.jsonl")
                t0 = time.perf_counter()
                summary = evaluate(spec, env_id, episodes, seed=seed, engine=engine, progress=progress,
                                   workers=workers, journal=journal, resume=resume)
                summary["wall_s"] = time.perf_counter() - t0
                if settings[spec, env_id]:
                    summary["policy_settings"] = settings[spec, env_id]
                atomic_write_text(file, json.dumps(summary, indent=1, allow_nan=True) + "\n")
                journal.unlink(missing_ok=True)
            results[env_id][label] = summary
    return write_report(results, policies, labels, envs, episodes, seed, engine, out)


def _policy_settings(spec: str, env_id: str) -> dict:
    """The settings of a scripted policy that depend on the scene (dwa-fixed's radius); {} for the others."""
    if spec != "dwa-fixed":
        return {}
    from proxemo_sim.policies.scripted import population_comfort

    return {"fixed_comfort": population_comfort(env_id)}


def _cell(summary: dict, key: str, fmt: str) -> str:
    value = summary.get(key)
    if not isinstance(value, dict) or value.get("n", 0) == 0 or not math.isfinite(value["mean"]):
        return "-"
    low, high = value["ci95"]
    text = fmt.format(value["mean"])
    if math.isfinite(low) and math.isfinite(high):
        text += f" [{fmt.format(low)}, {fmt.format(high)}]"
    return text


def write_report(results, policies, labels, envs, episodes, seed, engine, out: Path) -> dict:
    from proxemo_sim.files import atomic_write_text
    from proxemo_sim.provenance import git_revision, write_provenance

    walls = [s.get("wall_s") for per in results.values() for s in per.values()]
    timed = [w for w in walls if isinstance(w, (int, float))]
    if not timed:
        wall_text = "evaluation time not recorded (the pairs ran before the report kept it)"
    else:
        wall_text = f"{sum(timed) / 60:.0f} min of evaluation" + (
            f" ({len(walls) - len(timed)} pairs without a recorded time)" if len(timed) < len(walls) else "")
    lines = [
        "# Policies compared on every scenario",
        "",
        f"Made by `proxemo-sim report` on {time.strftime('%Y-%m-%d', time.gmtime())} at revision "
        f"`{git_revision()[:12]}`: {episodes} episodes per policy and scenario, seeds {seed}..{seed + episodes - 1} "
        f"(the same starts, goals and crowds for every policy), engine `{engine}`, {wall_text}.",
        "Each cell is the mean with its 95% interval (Wilson for rates, Student t for the others). Definitions: "
        "`proxemo_sim/eval/metrics.py` (REFERENCE section 9); nav time over successful episodes only; "
        "clearance from the robot's footprint to a 0.25 m body circle; comfort intrusion against each "
        "walker's true comfort space.",
        "",
        "Policies: " + ", ".join(f"`{label}` ({spec})" for label, spec in zip(labels, policies, strict=True)) + ".",
        "",
    ]
    for env_id in envs:
        lines += [f"## {env_id}", "", "| policy | " + " | ".join(c[1] for c in COLUMNS) + " |",
                  "|---|" + "---|" * len(COLUMNS)]
        for label in labels:
            summary = results[env_id][label]
            lines.append(f"| {label} | " + " | ".join(_cell(summary, k, f) for k, _, f in COLUMNS) + " |")
        lines.append("")
        lines += _by_emotion_table(results[env_id], labels)
    lines += ["## Plots", ""] + [f"![{title}]({key}.png)" for key, title in (TRADEOFF, *PLOTS)] + [""]
    notes = out / "notes.md"  # hand-written reading of the figures, kept across regenerations
    if notes.is_file():
        lines += ["## Notes", "", notes.read_text().strip(), ""]
    atomic_write_text(out / "README.md", "\n".join(lines))
    compact = {env_id: {label: {k: v for k, v in s.items() if k != "per_episode"} for label, s in per.items()}
               for env_id, per in results.items()}
    atomic_write_text(out / "results.json", json.dumps(compact, indent=1, allow_nan=True) + "\n")
    for key, title in PLOTS:
        _plot(results, labels, envs, key, title, out / f"{key}.png")
    _plot_tradeoff(results, labels, envs, out / f"{TRADEOFF[0]}.png")
    write_provenance(out / "README.md", "report",
                     {"policies": policies, "envs": envs, "episodes": episodes, "seed": seed, "engine": engine},
                     [seed + i for i in range(episodes)])
    return compact


def _by_emotion_table(per_policy: dict, labels) -> list[str]:
    """Markdown lines: each policy's comfort intrusion rate split by the true emotion of the person intruded
    on, for the emotions this scene's crowd has (none: no lines)."""
    from proxemo_sim.gait.skeleton import EMOTIONS

    present = [e for e in EMOTIONS if any(isinstance(per_policy[label].get(f"comfort_intrusion_rate_{e}"), dict)
                                          and per_policy[label][f"comfort_intrusion_rate_{e}"].get("n", 0) > 0
                                          for label in labels)]
    if not present:
        return []
    lines = ["Comfort intrusion by the true emotion of the person intruded on (share of steps inside the space "
             "of someone of that emotion):", "", "| policy | " + " | ".join(present) + " |",
             "|---|" + "---|" * len(present)]
    for label in labels:
        cells = [_cell(per_policy[label], f"comfort_intrusion_rate_{e}", "{:.3f}") for e in present]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines + [""]


def error_bars(value, rate: bool = False) -> tuple[float, float, float]:
    """(mean, below, above) of a figure ``{"mean", "ci95"[, "n"]}`` for matplotlib's error bars: a NaN mean where
    it has no value, 0 for a bound it lacks. An interval may not contain its mean (a rate of 0 or 1 with a t
    interval); bar lengths are kept non-negative. ``rate``: the interval clipped to [0, 1] first."""
    if not (isinstance(value, dict) and value.get("n", 1) > 0 and math.isfinite(value["mean"])):
        return math.nan, 0.0, 0.0
    low, high = value["ci95"]
    if rate:
        low, high = max(low, 0.0), min(high, 1.0)
    mean = value["mean"]
    return (mean, max(mean - low, 0.0) if math.isfinite(low) else 0.0,
            max(high - mean, 0.0) if math.isfinite(high) else 0.0)


def style_tradeoff_panel(ax, title: str, xlabel: str) -> None:
    """Title, labels and grid of one scene's trade-off panel (intrusions against time), as every trade-off plot
    draws them (this report's and ``scripts/emotion_effect.py``'s)."""
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel("comfort intrusion rate", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


def _plot_tradeoff(results, labels, envs, path: Path) -> None:
    """One panel per scenario: each policy at (mean nav time, mean comfort intrusion rate) with 95% intervals
    on both, so that a reader sees whether a comfort model moves the frontier (down and left is better)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(4, len(envs))
    rows = -(-len(envs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.2 * rows + 0.8), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "osD^vP*Xh"
    for ax, env_id in zip(axes.flat, envs, strict=False):
        for i, label in enumerate(labels):
            x, xl, xh = error_bars(results[env_id][label].get("nav_time"))
            y, yl, yh = error_bars(results[env_id][label].get("comfort_intrusion_rate"))
            if math.isfinite(x) and math.isfinite(y):
                ax.errorbar(x, y, xerr=[[xl], [xh]], yerr=[[yl], [yh]], fmt=markers[i % len(markers)],
                            color=colours[i % len(colours)], capsize=2, markersize=5, label=label)
        style_tradeoff_panel(ax, re.sub(r"-v\d+$", "", env_id.split("/")[-1]), "nav time (s), successful episodes")
    for ax in list(axes.flat)[len(envs):]:
        ax.set_visible(False)
    handles = [plt.Line2D([], [], linestyle="", marker=markers[i % len(markers)], color=colours[i % len(colours)])
               for i in range(len(labels))]
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)
    fig.suptitle(f"{TRADEOFF[1]} (mean, 95% intervals; lower left is better)", fontsize=11)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _plot(results, labels, envs, key: str, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    width = 0.8 / len(labels)
    x = np.arange(len(envs))
    fig, ax = plt.subplots(figsize=(max(8, 1.6 * len(envs)), 4.2))
    for i, label in enumerate(labels):
        means, errs = [], [[], []]
        for env_id in envs:
            mean, below, above = error_bars(results[env_id][label].get(key))
            means.append(mean)
            errs[0].append(below)
            errs[1].append(above)
        ax.bar(x + (i - (len(labels) - 1) / 2) * width, means, width, yerr=errs, capsize=2, label=label)
    ax.set_xticks(x, [re.sub(r"-v\d+$", "", e.split("/")[-1]) for e in envs])
    ax.set_ylabel(title)
    ax.set_title(f"{title} (mean, 95% interval)")
    # Below the axes: inside, the legend hid a scenario's bars.
    ax.legend(fontsize=8, ncol=min(len(labels), 6), loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
