"""The ``proxemo-sim`` command line.

Each stage of the pipeline keeps its own commands in a ``commands`` module that exposes
``register(subparsers)``; every parser it adds sets ``func`` to a callable taking the parsed
arguments and returning an exit code. Heavy imports happen inside those callables, so
``proxemo-sim --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that contribute sub-commands, in the order they appear in --help.
COMMAND_MODULES = (
    "proxemo_sim.envs.commands",
    "proxemo_sim.envs.soak",
    "proxemo_sim.eval.commands",
    "proxemo_sim.eval.report",
    "proxemo_sim.gait.commands",
    "proxemo_sim.proxemo.commands",
    "proxemo_sim.rl.commands",
    "proxemo_sim.viz.commands",
)


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    from proxemo_sim import __version__

    parser = argparse.ArgumentParser(
        prog="proxemo-sim",
        description="Socially aware navigation in MuJoCo after ProxEmo: environments, gaits, "
        "classifier, planners, evaluation and rerun recordings.",
    )
    parser.add_argument("--version", action="version", version=f"proxemo-sim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (CliError, FileNotFoundError, ValueError) as exc:
        print(f"proxemo-sim {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
