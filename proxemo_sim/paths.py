"""Where the data folders are: the top of a checkout, or inside an installed wheel.

A checkout has ``assets/``, ``envs/`` and ``policies/`` beside the ``proxemo_sim`` package; a wheel
carries them as ``proxemo_sim/_data/<name>`` (see ``pyproject.toml``). The checkout wins when both
exist, so an editable install always reads the files being edited.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """Return the folder ``name`` (``assets``, ``envs`` or ``policies``)."""
    if name not in ("assets", "envs", "policies"):
        raise ValueError(f"unknown data folder {name!r}; expected 'assets', 'envs' or 'policies'")
    for candidate in (_PACKAGE.parent / name, _PACKAGE / "_data" / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"proxemo_sim data folder {name!r} not found beside the package ({_PACKAGE.parent / name}) "
        f"nor inside it ({_PACKAGE / '_data' / name}); reinstall proxemo-sim"
    )


def asset(*parts: str) -> Path:
    """Path of a file under ``assets/``, e.g. ``asset('jackal', 'jackal.xml')``."""
    path = data_dir("assets").joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"asset {'/'.join(parts)!r} not found in {data_dir('assets')}")
    return path


def scenario_dir() -> Path:
    return data_dir("envs")


def policy_dir() -> Path:
    return data_dir("policies")
