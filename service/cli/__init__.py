"""The ``frde`` command line: one entry point, one module per subcommand.

Each module listed in ``COMMANDS`` exposes ``register(subparsers)``, which adds its
subparser and sets ``func`` (called with the parsed namespace, returns an exit code).
"""

from __future__ import annotations

import argparse
import gc as _gc  # (not ``gc``: the ``frde gc`` command is this package's module gc)
import importlib
import logging
import sys

from frde.solver import __version__

COMMANDS = [
    "frde.service.cli.point",
    "frde.service.cli.calibrate",
    "frde.service.cli.solve",
    "frde.service.cli.sweep",
    "frde.service.cli.optimize",
    "frde.service.cli.serve",
    "frde.service.cli.gc",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="frde",
        description="Fibre-reinforced dielectric elastomer actuators: nonlinear FE solves, "
        "parameter studies and a batch service.",
    )
    parser.add_argument("--version", action="version", version=f"frde {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """The ``frde`` command on ``argv`` (None: the process's own command line); returns the
    exit status.

    As the process's own command (``argv`` None: the ``frde`` script, ``python -m
    frde.service.cli``) it also manages the garbage collector, since the process ends when
    it returns: no collections while the parser and its modules load (start-up makes no
    garbage cycles worth the scans), then the start-up's objects frozen (``gc.freeze``: later
    collections skip them) before the command runs, and everything frozen again after it, so
    that the interpreter's exit skips its final collection of every object. B3a's ``frde
    solve``: ~0.1 s less CPU, most of it the exit's (benchmarks/b3a_process.py)."""
    own = argv is None
    if own:
        _gc.disable()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        logging.basicConfig(
            level=logging.WARNING - 10 * min(args.verbose, 2),
            format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        )
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        if own:
            _gc.freeze()
            _gc.enable()
        try:
            return int(args.func(args) or 0)
        except (ValueError, FileNotFoundError) as exc:  # bad input: a clear message
            print(f"frde {args.command}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
    finally:
        if own:
            _gc.freeze()
            _gc.enable()
