"""Writing files so that a reader never sees half of one (write a temporary file, then rename), and
reading JSON and safetensors files so that any malformed one gives one ValueError naming it."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def _plain_mode(fd: int) -> None:
    """mkstemp makes a file private (0600); give it the mode a plain open() would (0666 - umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` (creating its folder); on any error nothing is left behind."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: str | Path, payload: bytes) -> None:
    """Write ``payload`` to ``path`` (creating its folder); on any error nothing is left behind."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:  # closes fd whatever happens next
            _plain_mode(f.fileno())
            f.write(payload)
        os.replace(tmp, path)
    except OSError as exc:  # a full disk: say which file, leave the old one
        Path(tmp).unlink(missing_ok=True)
        raise OSError(f"could not write {path} ({exc.strerror or exc})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (or its type name), for one-line error messages."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _no_constants(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def read_json(path: str | Path) -> Any:
    """The parsed contents of a JSON file (strict JSON: no NaN or Infinity).

    A missing file raises FileNotFoundError; any other problem (unreadable, not UTF-8, not JSON, nested
    too deeply for the parser) a ValueError whose one-line message starts with the path.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found")
    try:
        text = path.read_bytes().decode("utf-8")
        return json.loads(text, parse_constant=_no_constants)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start}); expected a JSON file") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except ValueError as exc:  # NaN / Infinity, or an integer too long to convert
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise ValueError(f"{path}: JSON nested too deeply") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror or exc})") from None


@contextmanager
def removed_on_failure(folder: str | Path, keep: tuple[str, ...]):
    """For the body of a run writing into ``folder``: if it fails (an error, a full disk, Ctrl-C) before any
    of the files ``keep`` (relative to the folder: a checkpoint, a snapshot) exists, and the folder did not
    exist before, the folder goes."""
    folder = Path(folder)
    created = not folder.exists()
    try:
        yield folder
    except BaseException:
        if created and folder.is_dir() and not any((folder / name).exists() for name in keep):
            shutil.rmtree(folder, ignore_errors=True)
        raise


def write_safetensors(path: str | Path, tensors: dict, metadata: dict[str, str] | None = None) -> None:
    """Write torch ``tensors`` to ``path`` atomically (a temporary file beside it, then a rename): a failed
    write (a full disk) leaves what was there and raises OSError naming the file."""
    from safetensors import SafetensorError
    from safetensors.torch import save_file

    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        _plain_mode(fd)
    finally:
        os.close(fd)
    try:
        save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, tmp, metadata=metadata)
        os.replace(tmp, path)
    except SafetensorError as exc:  # safetensors reports the OS's write errors as its own
        raise OSError(f"could not write {path} ({first_line(exc)})") from None
    finally:
        Path(tmp).unlink(missing_ok=True)


def read_safetensors(path: str | Path) -> dict:
    """The tensors of a safetensors file (torch tensors on the CPU); never unpickles anything.

    A missing file raises FileNotFoundError; a file that is not valid safetensors a ValueError naming it.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError, TypeError, RuntimeError) as exc:
        raise ValueError(f"{path}: not a readable safetensors file ({first_line(exc)})") from None


def check_output_path(path: str | Path, option: str, is_file: bool | None) -> None:
    """Fail early, before any work, on an output path that cannot be written: one under an existing file
    (a "folder" that is a file), or, for a file (``is_file`` True), an existing folder, for a folder (False) an
    existing file (None: either). ``option`` names the argument."""
    p = Path(path)
    for parent in p.parents:
        if parent.exists() and not parent.is_dir():
            raise ValueError(f"{option} {path}: {parent} is a file, not a folder")
    if is_file is True and p.is_dir():
        raise ValueError(f"{option} {path}: is a folder; expected a file name")
    if is_file is False and p.exists() and not p.is_dir():
        raise ValueError(f"{option} {path}: is a file; expected a folder")
