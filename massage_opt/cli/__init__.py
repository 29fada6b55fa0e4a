"""The ``massage-opt`` command line. Each subcommand lives in its own module of this package
and exposes ``register(subparsers)``; errors of the library become one line and exit code 2."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from ..errors import MassageOptError

# Subcommand modules, in the order ``--help`` lists them.
_COMMANDS = ["info", "analyze", "plan", "check", "simulate", "reproduce"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="massage-opt", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in _COMMANDS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}":
                continue  # capability not installed in this build
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s"
    )
    try:
        return int(args.func(args) or 0)
    except MassageOptError as exc:
        print(f"massage-opt {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
