"""Command-line arguments from a dataclass, CleanRL style: each field's docstring is its ``--help``.

    @dataclass
    class Args:
        seed: int = 0
        '''seed of the run'''

``parse(Args)`` turns every field into ``--field-name`` (booleans into on/off flags) and returns an
``Args``. Shared by the scripts in this folder (they run with this folder on ``sys.path``).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
import typing
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """The string literal right after each annotated field in the class body."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, after in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def build_parser(cls: type, description: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description or (cls.__doc__ or "").strip().splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        kind = hints[f.name]
        helptext = docs.get(f.name, "")
        if kind is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=helptext)
        else:
            parser.add_argument(flag, type=_converter(kind), default=default, help=helptext)
    return parser


def _converter(kind: Any) -> Callable[[str], Any]:
    """``int``, ``str``, ``float``, ``Path``; ``X | None`` reads the word 'none' as None."""
    args = typing.get_args(kind)
    if type(None) in args:
        base = next(a for a in args if a is not type(None))
        return lambda text: None if text.lower() == "none" else base(text)
    return kind


def from_namespace(cls: type[T], namespace: argparse.Namespace) -> T:
    return cls(**{f.name: getattr(namespace, f.name) for f in dataclasses.fields(cls)})  # type: ignore[arg-type]


def parse(cls: type[T], argv: list[str] | None = None) -> T:
    return from_namespace(cls, build_parser(cls).parse_args(argv))
