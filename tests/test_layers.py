"""The packages are layers: each imports only from its own layer and those below (at module level or
inside a function alike), so that a change to a lower stage never has to know about a higher one."""

import ast
from pathlib import Path

import proxemo_sim

# Bottom to top. The top-level helper modules (files, paths, timing, provenance) are below everything.
LAYERS = ("files paths timing provenance _moved", "gait", "sim", "sensors", "proxemo", "perception", "fusion", "envs",
          "policies", "rl", "eval", "viz", "bench", "cli")
LEVEL = {name: level for level, names in enumerate(LAYERS) for name in names.split()}
ROOT = Path(proxemo_sim.__file__).parent


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "proxemo_sim" and len(parts) > 1 and parts[1] in LEVEL:
                yield node.lineno, parts[1]


def test_every_module_belongs_to_a_layer():
    tops = {p.stem if p.is_file() else p.name for p in ROOT.iterdir()
            if (p.suffix == ".py" or (p / "__init__.py").exists()) and p.name != "__init__.py"}
    assert tops <= set(LEVEL), sorted(tops - set(LEVEL))


def test_layers_only_import_downward():
    upward = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel == Path("__init__.py"):
            continue  # the package root registers the environments
        own = rel.parts[0].removesuffix(".py")
        for line, target in _imports(path):
            if LEVEL[target] > LEVEL[own]:
                upward.append(f"{rel}:{line} ({own}) imports {target}")
    assert not upward, "\n".join(upward)


def test_old_module_names_still_import_with_a_warning():
    import importlib
    import sys

    import pytest

    from proxemo_sim import _moved

    for old, new in (("proxemo_sim.nav.dwa", "proxemo_sim.policies.dwa"),
                     ("proxemo_sim.sensors.perception", "proxemo_sim.perception.pipeline")):
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=new):
            module = importlib.import_module(old)
        assert module is importlib.import_module(new)
    for new in _moved.MOVED.values():  # every new name exists
        importlib.import_module(new)
