"""The ``proxemo-sim`` command line.

Every command lives in this package, one module per stage of the pipeline, each exposing
``register(subparsers)``; every parser it adds sets ``func`` to a callable taking the parsed
arguments and returning an exit code. Heavy imports happen inside those callables, so
``proxemo-sim --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from os import PathLike

# Modules that contribute sub-commands, in the order they appear in --help.
COMMAND_MODULES = (
    "proxemo_sim.cli.envs",
    "proxemo_sim.cli.soak",
    "proxemo_sim.cli.eval",
    "proxemo_sim.cli.report",
    "proxemo_sim.cli.gait",
    "proxemo_sim.cli.proxemo",
    "proxemo_sim.cli.rl",
    "proxemo_sim.cli.viz",
)


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill PID``), raised where the command is, so that it ends as after Ctrl-C: what it had
    finished is kept (a background job started from a script ignores Ctrl-C's SIGINT, so ``kill`` is how such
    jobs are stopped)."""


def _raise_terminated(signum, frame):
    raise Terminated()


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


# Output options every command may have: (attribute, option, a file (True) or a folder (None: either)).
OUTPUT_OPTIONS = (("json", "--json", True), ("png", "--png", True), ("out", "--out", None),
                  ("out_dir", "--out-dir", False))


def check_outputs(args: argparse.Namespace) -> None:
    """Output paths that cannot be written fail before the work starts (not after it, losing it)."""
    from proxemo_sim.files import check_output_path

    for attribute, option, is_file in OUTPUT_OPTIONS:
        value = getattr(args, attribute, None)
        if isinstance(value, bool) or not isinstance(value, (str, PathLike)) or not str(value):
            continue  # unset, or a flag of that name
        check_output_path(value, option, is_file)  # --out: a file for some commands, a folder for others


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    main_thread = threading.current_thread() is threading.main_thread()  # (signal handlers live there only)
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if main_thread else None
    try:
        check_outputs(args)
        return int(args.func(args) or 0)
    except (CliError, FileNotFoundError, ValueError) as exc:
        print(f"proxemo-sim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path the system refuses, a full disk: one line, nothing half-written left
        print(f"proxemo-sim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"proxemo-sim {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:  # Ctrl-C: what the command had finished is kept (its help says what resumes)
        print(f"proxemo-sim {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if main_thread:  # (None: a handler set outside Python; the default then)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


if __name__ == "__main__":
    sys.exit(main())
