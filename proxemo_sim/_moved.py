"""Old module names that moved in the 0.2 layout (docs/architecture.md), still importable for a while:
each resolves to the module under its new name, with a DeprecationWarning."""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

MOVED = {
    "proxemo_sim.nav.costmap": "proxemo_sim.fusion.costmap",
    "proxemo_sim.nav.proxemics": "proxemo_sim.fusion.proxemics",
    "proxemo_sim.nav.dwa": "proxemo_sim.policies.dwa",
    "proxemo_sim.nav.greedy": "proxemo_sim.policies.greedy",
    "proxemo_sim.nav.policies": "proxemo_sim.policies.scripted",
    "proxemo_sim.nav.benchmarks": "proxemo_sim.policies.benchmarks",
    "proxemo_sim.sensors.perception": "proxemo_sim.perception.pipeline",
    "proxemo_sim.sensors.tracking": "proxemo_sim.perception.tracking",
    "proxemo_sim.sensors.benchmarks": "proxemo_sim.perception.benchmarks",
    "proxemo_sim.envs.pipeline_bench": "proxemo_sim.bench.pipeline",
    "proxemo_sim.envs.commands": "proxemo_sim.cli.envs",
    "proxemo_sim.eval.commands": "proxemo_sim.cli.eval",
    "proxemo_sim.gait.commands": "proxemo_sim.cli.gait",
    "proxemo_sim.proxemo.commands": "proxemo_sim.cli.proxemo",
    "proxemo_sim.rl.commands": "proxemo_sim.cli.rl",
    "proxemo_sim.viz.commands": "proxemo_sim.cli.viz",
}
_GONE_PACKAGES = {"proxemo_sim.nav": "proxemo_sim.fusion and proxemo_sim.policies"}


class _MovedFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED or fullname in _GONE_PACKAGES:
            return importlib.util.spec_from_loader(fullname, self, is_package=fullname in _GONE_PACKAGES)
        return None

    def create_module(self, spec):
        if spec.name in _GONE_PACKAGES:
            warnings.warn(f"{spec.name} was split into {_GONE_PACKAGES[spec.name]}; the old name will go away",
                          DeprecationWarning, stacklevel=2)
            module = types.ModuleType(spec.name)
            module.__path__ = []
            return module
        warnings.warn(f"{spec.name} moved to {MOVED[spec.name]}; the old name will go away", DeprecationWarning,
                      stacklevel=2)
        return importlib.import_module(MOVED[spec.name])  # the module itself, under both names

    def exec_module(self, module) -> None:
        pass


def install() -> None:
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())  # last: a real module of the name always wins
