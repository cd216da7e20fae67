"""`vgtraj <command>`: a thin dispatcher. Each stage registers its own commands.

A stage's ``cli`` module exposes ``register(commands, bench)``: ``commands`` and ``bench`` are argparse
sub-parser collections; every parser sets ``func`` (called with the parsed namespace, returns an exit
code). Heavy imports (torch, libsumo) stay inside the command functions so ``--help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from vgtraj.errors import VgtrajError

STAGE_CLIS = (
    "vgtraj.sources.cli",  # inspect
    "vgtraj.sources.sumo_cli",  # sumo
    "vgtraj.raster.cli",  # rasterize, info, preview, bench raster
    "vgtraj.extract.cli",  # extract, roundtrip, bench extract
    "vgtraj.training.cli",  # train, generate, bench generate, bench train
    "vgtraj.metrics.cli",  # eval, sweep
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vgtraj",
        description="Traffic trajectory proposals from a video GAN on bird's-eye-view occupancy videos.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging and full tracebacks")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench_parser = commands.add_parser("bench", help="throughput benchmarks (JSON output)")
    bench = bench_parser.add_subparsers(dest="bench", metavar="WHAT")
    bench_parser.set_defaults(func=lambda args: bench_parser.print_help() or 2)
    for name in STAGE_CLIS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # stage not built in this checkout
                continue
            raise
        module.register(commands, bench)
    return parser


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at emit time (pytest and notebooks swap and close it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def _configure_logging(verbose: bool) -> None:
    """Messages of vgtraj's own loggers go to stderr, once; libraries (Lightning) keep their own handlers."""
    log = logging.getLogger("vgtraj")
    if not log.handlers:
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(handler)
    log.setLevel(logging.DEBUG if verbose else logging.INFO)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if rest and not getattr(args, "accepts_extra", False):
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    if rest:
        args.extra = rest
    _configure_logging(args.verbose)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except VgtrajError as exc:
        if args.verbose:
            raise
        print(f"vgtraj {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vgtraj {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `vgtraj info ... | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
