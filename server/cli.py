"""The ``teachd`` command.

Subcommands register themselves: the daemon's own (``serve``, ``migrate``,
``keys``, ``replay``, ``cohort``) from modules listed in ``_BUILTIN``; those of ``sim``
and ``clients`` (``bench``, ``rig``, ``demo``...) through the
``teachd.commands`` entry-point group, so ``server`` never imports them.
Each registrar is ``register(subparsers)`` and sets ``func`` on its parser.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
from importlib.metadata import entry_points

_BUILTIN: list[str] = ["server.commands.serve", "server.commands.admin", "server.commands.cohorts"]


class Parser(argparse.ArgumentParser):
    """argparse, taking a word that starts like a negative number (``-2,-1,0``, ``-1e-3``) as a value, not an
    option, so ``--eps -2,-1,0`` works as written. Python's own parser does so from 3.13 on (its
    ``_negative_number_matcher`` became this pattern); before, only a lone number (``-2``) passed. No teachd option
    starts with a digit, so none is mistaken the other way. Subcommands' parsers (``add_subparsers``, of every
    package) are of this class too."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER


_NEGATIVE_NUMBER = re.compile(r"^-\.?\d")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="teachd", description="teachd: teacher-as-a-service for curricula")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _BUILTIN:
        importlib.import_module(module).register(sub)
    for ep in sorted(entry_points(group="teachd.commands"), key=lambda e: e.name):
        try:
            registrar = ep.load()
        except ImportError as exc:  # an optional extra is missing: say so only if that command is asked for
            p = sub.add_parser(ep.name, help=f"(unavailable: {exc})")
            p.set_defaults(func=lambda args, exc=exc: _unavailable(args, exc))
            continue
        registrar(sub)
    return parser


def _unavailable(args, exc) -> int:
    print(f"teachd {args.command}: unavailable here ({exc}); install the extra that provides it", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
