"""Tables and a trade-off plot of the emotion agents over training seeds (docs/results/emotion_agents.md).

    .venv/bin/python scripts/emotion_effect.py [REPORT_DIR] [OUT_DIR]

REPORT_DIR (default runs/emotion_agents/report) holds the ``results.json`` that ``proxemo-sim report`` wrote for
the agents of ``scripts/emotion_agents.sh`` (folders ``<variant>-seed<k>``); OUT_DIR (default docs/results) gets
``emotion_agents.md`` and ``emotion_agents.png``: every figure a mean over training seeds with a Student-t
95% interval over seeds (``proxemo_sim.eval.over_seeds``).
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = ("lidar", "pedestrians", "emotions", "true_emotions")
ROWS = (("success_rate", "success", "{:.2f}"), ("collision_rate", "collision", "{:.2f}"),
        ("nav_time", "nav time (s)", "{:.1f}"), ("comfort_intrusion_rate", "comfort intrusion", "{:.3f}"))


def _shown(path: Path) -> Path:
    path = path.resolve()
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def _fmt(cell: dict, fmt: str, rate: bool) -> str:
    """The mean and its interval; a rate's interval clipped to [0, 1] (a t interval over 3 seeds is not)."""
    if not math.isfinite(cell["mean"]):
        return "-"
    low, high = cell["ci95"]
    if rate:
        low, high = max(low, 0.0), min(high, 1.0)
    text = fmt.format(cell["mean"])
    return text + (f" [{fmt.format(low)}, {fmt.format(high)}]" if math.isfinite(low) else "")


def main() -> int:
    from proxemo_sim.eval.over_seeds import ALL_SCENES, by_variant
    from proxemo_sim.files import atomic_write_text
    from proxemo_sim.provenance import git_revision

    report = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "runs/emotion_agents/report"
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "docs/results"
    results = json.loads((report / "results.json").read_text())
    table = by_variant(results)
    variants = [v for v in ORDER if v in table] + sorted(set(table) - set(ORDER))
    seeds = {v: sorted(table[v][ALL_SCENES]["success_rate"]["per_seed"]) for v in variants}
    scenes = [*results, ALL_SCENES]
    lines = ["# Agents with and without emotions, over training seeds", "",
             f"Made by `scripts/emotion_effect.py` from `{_shown(report)}/results.json` at revision "
             f"`{git_revision()[:12]}`. Each figure is the mean over training seeds of an agent's mean over the "
             "report's episodes, with a Student-t 95% interval over seeds (with 3 seeds the interval is wide: "
             "4.3 standard errors). Agents: " +
             "; ".join(f"`{v}` ({', '.join(seeds[v])})" for v in variants) + ".", ""]
    for key, title, fmt in ROWS:
        lines += [f"## {title}", "", "| scene | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
        for scene in scenes:
            name = scene if scene == ALL_SCENES else re.sub(r"-v\d+$", "", scene.split("/")[-1])
            cells = [_fmt(table[v][scene][key], fmt, key.endswith("_rate")) for v in variants]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["![comfort intrusions against navigation time, over seeds](emotion_agents.png)", ""]
    atomic_write_text(out / "emotion_agents.md", "\n".join(lines))
    _plot(table, variants, scenes, out / "emotion_agents.png")
    print("wrote", out / "emotion_agents.md", "and", out / "emotion_agents.png")
    return 0


def _bars(cell: dict, rate: bool = False) -> list[list[float]]:
    """matplotlib's [[below], [above]] of a cell (``eval.report.error_bars``)."""
    from proxemo_sim.eval.report import error_bars

    _, below, above = error_bars(cell, rate)
    return [[below], [above]]


def _plot(table, variants, scenes, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from proxemo_sim.eval.over_seeds import ALL_SCENES
    from proxemo_sim.eval.report import style_tradeoff_panel

    cols = 3
    rows = -(-len(scenes) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.2 * rows + 0.8), squeeze=False)
    for ax, scene in zip(axes.flat, scenes, strict=False):
        for i, variant in enumerate(variants):
            x, y = table[variant][scene]["nav_time"], table[variant][scene]["comfort_intrusion_rate"]
            if not (math.isfinite(x["mean"]) and math.isfinite(y["mean"])):
                continue
            ax.errorbar(x["mean"], y["mean"], xerr=_bars(x), yerr=_bars(y, rate=True), fmt="osD^"[i % 4],
                        capsize=2, color=f"C{i}", label=variant)
        style_tradeoff_panel(ax, scene if scene == ALL_SCENES else re.sub(r"-v\d+$", "", scene.split("/")[-1]),
                             "nav time (s)")
    for ax in list(axes.flat)[len(scenes):]:
        ax.set_visible(False)
    handles = [plt.Line2D([], [], linestyle="", marker="osD^"[i % 4], color=f"C{i}") for i in range(len(variants))]
    fig.legend(handles, variants, loc="lower center", ncol=len(variants), fontsize=9, frameon=False)
    fig.suptitle("agents: comfort intrusions against navigation time (mean over training seeds, 95% interval)",
                 fontsize=11)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
