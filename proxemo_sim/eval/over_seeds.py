"""Figures over training seeds: a report's agents, grouped by variant, each seed one sample.

An agent's figure on a scene (its mean over the report's episodes) depends on the training seed as much as on
the episodes; comparing two observations by one run each compares two draws. :func:`by_variant` groups a
report's labels ``<variant>-seed<k>`` and gives, per scene and metric, the mean over seeds with a Student-t
interval over seeds (each seed's episode mean is one sample), and the same for the mean over scenes.
"""

from __future__ import annotations

import math
import re

import numpy as np

from proxemo_sim.eval.metrics import mean_interval

_SEEDED = re.compile(r"^(?P<variant>.+)-seed(?P<seed>\d+)$")
METRICS = ("success_rate", "collision_rate", "nav_time", "comfort_intrusion_rate", "min_clearance", "path_length")
ALL_SCENES = "all scenes"  # the key of the mean over scenes


def variant_of(label: str) -> tuple[str, int]:
    """(variant, seed) of a label ``<variant>-seed<k>``; ValueError for any other label."""
    match = _SEEDED.match(label)
    if match is None:
        raise ValueError(f"agent label {label!r} does not end in -seed<k>; expected folders named <variant>-seed<k>")
    return match["variant"], int(match["seed"])


def by_variant(results: dict, metrics: tuple[str, ...] = METRICS) -> dict:
    """``{variant: {scene or ALL_SCENES: {metric: {"mean", "ci95", "seeds", "per_seed"}}}}`` from a report's
    ``results.json`` (``{env_id: {label: summary}}``). A seed whose figure is missing on a scene (no
    successful episode for nav time) is left out of that cell; the mean over scenes takes, per seed, the mean
    of the scenes where it has the figure."""
    seeds: dict[str, set[int]] = {}
    for per in results.values():
        for label in per:
            variant, seed = variant_of(label)
            seeds.setdefault(variant, set()).add(seed)
    out: dict = {}
    for variant, found in seeds.items():
        labels = [f"{variant}-seed{k}" for k in sorted(found)]
        cells: dict = {}
        for metric in metrics:
            table = np.full((len(labels), len(results)), math.nan)  # seed x scene
            for j, per in enumerate(results.values()):
                for i, label in enumerate(labels):
                    value = per.get(label, {}).get(metric)
                    if isinstance(value, dict) and value.get("n", 0) > 0 and value.get("mean") is not None:
                        table[i, j] = value["mean"]
            for j, env_id in enumerate(results):
                cells.setdefault(env_id, {})[metric] = _cell(table[:, j], labels)
            with np.errstate(invalid="ignore"):
                over_scenes = np.array([np.nanmean(row) if np.isfinite(row).any() else math.nan for row in table])
            cells.setdefault(ALL_SCENES, {})[metric] = _cell(over_scenes, labels)
        out[variant] = cells
    return out


def _cell(values: np.ndarray, labels: list[str]) -> dict:
    mean, low, high, n = mean_interval(values)
    per_seed = {label: (float(v) if math.isfinite(v) else None) for label, v in zip(labels, values, strict=True)}
    return {"mean": mean, "ci95": [low, high], "seeds": n, "per_seed": per_seed}
