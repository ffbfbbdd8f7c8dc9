"""What the ``teachd`` subcommands of ``sim`` and ``clients`` share in their options: comma-separated lists.

``--eps -2,-1,0`` works as written (not only ``--eps=-2,-1,0``) because the ``teachd`` parser
(``server.cli.Parser``) takes a word that starts like a negative number as a value, never as an option.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def comma_list(kind: Callable[[str], T]) -> Callable[[str], list[T]]:
    """An argparse ``type``: ``"-2, -1,0"`` -> ``[-2.0, -1.0, 0.0]`` for ``float``; empty items are skipped."""
    name = getattr(kind, "__name__", "value")

    def parse(text: str) -> list[T]:
        items = [x.strip() for x in text.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"give one {name} at least (comma-separated: -2,-1,0)")
        try:
            return [kind(x) for x in items]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of {name} values "
                                             "(like -2,-1,0)") from None
    parse.__name__ = f"comma-separated {name}"
    return parse
