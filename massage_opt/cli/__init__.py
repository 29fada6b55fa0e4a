"""The ``massage-opt`` command line. Each subcommand lives in its own module of this package
and exposes ``register(subparsers)``; errors of the library and of the file system become one
line and exit code 2, Ctrl-C (SIGINT) and SIGTERM one line and exit code 130 and 143."""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import json
import logging
import os
import sys

from massage_opt._interrupt import ExitOnSignal, Interrupted, raise_if_interrupted
from massage_opt._version import __version__
from massage_opt.errors import MassageOptError

#: Subcommands, in the order ``--help`` lists them, with their one-line help. Each lives in
#: the module of its name and is imported only when it runs: ``massage-opt --help`` loads
#: none of the pipeline (no CasADi, Pinocchio, PyBullet, scipy.stats).
COMMANDS: dict[str, str] = {
    "info": "print the robot model, tool frames at home and a kinematics check",
    "analyze": "features of a force recording or a run log, optionally against the expert",
    "plan": "plan a technique cycle (CasADi OCP) and write the plan or trajectory",
    "check": "validate a trajectory file against the robot's joint limits",
    "simulate": "run a technique in PyBullet under the admittance and log it",
    "reproduce": "plan, simulate and compare all four techniques with the paper",
    "replay": "write (and open) the 3D replay of a saved run log",
    "sweep": "run every technique across patients, tissues and faults (local or Ray)",
}


def _common() -> argparse.ArgumentParser:
    """The options every subcommand takes (also before the command: ``massage-opt -v plan``)."""
    common = argparse.ArgumentParser(add_help=False)
    # SUPPRESS: unset here leaves the value the top level gave
    common.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                        help="log progress details on stderr")  # fmt: skip
    common.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                        help="print the result as one JSON document on stdout (the messages "
                        "go to stderr)")  # fmt: skip
    return common


def add_command(subparsers: argparse._SubParsersAction, name: str) -> argparse.ArgumentParser:
    """The subparser of command ``name``, with its help line (:data:`COMMANDS`) and the
    common options (``-v``, ``--json``). A command's ``run(args)`` leaves its result, the
    ``--json`` document, in ``args.summary`` (JSON-ready: ``massage_opt._io.jsonable``)."""
    text = COMMANDS[name]
    return subparsers.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".",
                                 parents=[_common()])  # fmt: skip


def add_cache_option(parser: argparse.ArgumentParser) -> None:
    """``--no-cache``: plan every technique afresh instead of taking an identical request's
    plan from the plan cache (:mod:`massage_opt.planner.cache`). ``plan_cache(args)`` gives
    the ``cache`` argument of the planners."""
    parser.add_argument(
        "--no-cache", action="store_true",
        help="plan afresh, without the plan cache ($MASSAGE_OPT_PLAN_CACHE, default "
        "~/.cache/massage_opt/plans; keyed by the request and the library's code)",
    )  # fmt: skip


def plan_cache(args: argparse.Namespace) -> bool:
    """The planners' ``cache`` argument for a command's ``--no-cache``: True (the default
    cache, unless ``$MASSAGE_OPT_PLAN_CACHE`` is ``off``) or False."""
    return not getattr(args, "no_cache", False)


def progress_line(line: str) -> None:
    """A progress message: indented, on stderr (stdout keeps the result), at once."""
    print(f"  {line}", file=sys.stderr, flush=True)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; only the subcommand ``argv`` names gets its arguments (its module is
    imported then), the others are listed with their help."""
    chosen = next((a for a in (argv or []) if a in COMMANDS), None)
    parser = argparse.ArgumentParser(
        prog="massage-opt",
        description="Plan and execute robotic massage: technique models, CasADi motion "
        "planning, TOPPRA/Ruckig timing, PyBullet execution under adaptive admittance.",
        epilog="Library, usage and file-system errors are one line on stderr with exit code "
        "2; a safety event exits 1; Ctrl-C 130, SIGTERM 143. 'massage-opt COMMAND --help' "
        "lists a command's options.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    parser.add_argument("--json", action="store_true",
                        help="print the result as JSON on stdout, messages on stderr")  # fmt: skip
    parser.add_argument("--version", action="version", version=f"massage-opt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, text in COMMANDS.items():
        if name == chosen:
            importlib.import_module(f"{__name__}.{name}").register(sub)
        else:
            sub.add_parser(name, help=text)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``massage-opt`` and return its exit code: 0 done, 1 a safety event or violation,
    2 a library, usage or file-system error, 130 / 143 stopped by SIGINT / SIGTERM (the
    signal handlers are restored on return)."""
    with ExitOnSignal("massage-opt") as guard:
        try:
            return _run(argv, guard)
        except Interrupted as exc:
            return guard.finish(exc)


def _run(argv: list[str] | None, guard: ExitOnSignal) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    guard.prog = f"massage-opt {args.command}"
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s"
    )
    try:
        if args.json:  # stdout holds the JSON document alone
            with contextlib.redirect_stdout(sys.stderr):
                code = int(args.func(args) or 0)
            # the commands leave JSON-ready data (massage_opt._io.jsonable): numpy stays
            # out of the front door
            print(json.dumps(getattr(args, "summary", {}), indent=2, allow_nan=False))
        else:
            code = int(args.func(args) or 0)
        raise_if_interrupted()  # CasADi may have swallowed the handler's exception
        return code
    except MassageOptError as exc:
        raise_if_interrupted()  # e.g. a solve that failed because the signal stopped it
        print(f"massage-opt {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader of stdout went away (massage-opt info | head -1): stop quietly, as
        # Unix tools do, and keep Python from complaining again when it flushes at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # the library turns what it foresees into MassageOptError
        raise_if_interrupted()
        print(f"massage-opt {args.command}: error: {os_error_line(exc)}", file=sys.stderr)
        return 2
    except Exception:
        raise_if_interrupted()  # e.g. CasADi's RuntimeError for a KeyboardInterrupt
        raise


def os_error_line(exc: OSError) -> str:
    """One line for an ``OSError`` the library did not translate: the file, the OS's
    words and what to check."""
    name = errno.errorcode.get(exc.errno, "") if exc.errno else ""
    what = (exc.strerror or str(exc)) + (f" ({name})" if name else "")
    files = [str(f) for f in (exc.filename, exc.filename2) if f is not None]
    where = f"{' -> '.join(files)}: " if files else ""
    return f"{where}{what}; check the path, its permissions and the free space"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
