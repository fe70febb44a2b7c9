"""Where a result came from: the record written beside every output that holds figures.

``write_provenance(output, command, config, seeds, argv)`` writes ``<output>.provenance.json``: the
command and its ``proxemo-sim`` arguments (run ``proxemo-sim ARGV...`` again to reproduce the output),
the resolved configuration (defaults filled in), the seeds, the git revision of the code, the
versions of the packages that shape the figures, the machine and the time. Nothing here imports
the heavy packages: versions come from the installed distributions' metadata.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from proxemo_sim.files import atomic_write_text

SUFFIX = ".provenance.json"
# Distributions whose versions can change the figures (simulation, learning, numerics).
PACKAGES = ("proxemo_sim", "mujoco", "gymnasium", "numpy", "numba", "scipy", "torch", "stable_baselines3")


def git_revision() -> str:
    """HEAD of the checkout this package runs from, with ``-dirty`` when proxemo_sim/ has uncommitted
    changes; ``unknown`` outside a git checkout."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "proxemo_sim"], cwd=root,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str]:
    """Installed versions of ``names`` (``not installed`` for a missing one) and Python's."""
    versions = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def machine() -> dict[str, Any]:
    import os

    return {"system": platform.system(), "release": platform.release(), "machine": platform.machine(),
            "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()}


def provenance_path(output: str | Path) -> Path:
    """``<output>.provenance.json``, beside the output."""
    output = Path(output)
    return output.with_name(output.name + SUFFIX)


def provenance_record(command: str, config: dict[str, Any], seeds: Any, argv: list[str] | None = None) -> dict:
    """The record for one run of ``proxemo-sim COMMAND``; ``argv`` are its arguments after ``proxemo-sim``
    (None: this process's own command line)."""
    return {
        "command": command,
        "argv": list(sys.argv[1:] if argv is None else argv),
        "config": config,
        "seeds": seeds,
        "git_revision": git_revision(),
        "packages": package_versions(),
        "machine": machine(),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def command_argv(command: str, options: dict[str, Any]) -> list[str]:
    """``proxemo-sim`` arguments that give ``options`` (a parsed namespace's fields) again: ``--name value``
    per option, a bare ``--name`` for True (store_true flags); None and False are left out, so a flag
    whose default is on (``--no-name``) needs its own argv."""
    argv = [command]
    for name, value in options.items():
        flag = "--" + name.replace("_", "-")
        if value is None or value is False:
            continue
        argv += [flag] if value is True else [flag, str(value)]
    return argv


def write_command_provenance(output: str | Path, args: Any, seeds: Any) -> Path:
    """``write_provenance`` for a command's parsed arguments (an ``argparse.Namespace`` from the CLI)."""
    options = {k: v for k, v in vars(args).items() if k not in ("func", "command")}
    return write_provenance(output, args.command, options, seeds, command_argv(args.command, options))


def write_provenance(output: str | Path, command: str, config: dict[str, Any], seeds: Any,
                     argv: list[str] | None = None) -> Path:
    """Write the record of ``output`` beside it (atomically); returns its path."""
    path = provenance_path(output)
    record = provenance_record(command, config, seeds, argv)
    atomic_write_text(path, json.dumps(record, indent=2, default=str) + "\n")
    return path
