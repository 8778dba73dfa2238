"""The thin command line: parse, call the public API, print.

Each stage registers its own subcommands from ``pipeline/<stage>/commands.py``
(a ``register(subparsers)`` function whose parsers set ``func``).  Heavy
imports happen inside the handlers so ``pipeline --help`` stays fast.

Exit codes: 0 success; 1 some items of a batch failed; 2 bad input or
parameters (a :class:`pipeline.errors.PipelineError`); 3 an internal error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback

from pipeline import __version__
from pipeline.errors import PipelineError

#: Modules that contribute subcommands, in the order they appear in --help.
COMMAND_MODULES = (
    "pipeline.track.commands",
    "pipeline.fit.commands",
    "pipeline.sim.commands",
    "pipeline.synth.commands",
    "pipeline.bridge.commands",
    "pipeline.bench.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pipeline",
        description="Drop impact on elastic strips: track recordings, fit the spreading law, "
                    "simulate the elastica, compare and report.")
    parser.add_argument("--version", action="version", version=f"pipeline {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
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
        rc = args.func(args)
    except PipelineError as exc:
        print(f"pipeline {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pipeline {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: say so in one line, traceback on request
        if args.debug or os.environ.get("PIPELINE_DEBUG"):
            traceback.print_exc()
        print(f"pipeline {args.command}: internal error: {type(exc).__name__}: {exc} "
              f"(rerun with --debug for the traceback)", file=sys.stderr)
        return 3
    return int(rc or 0)


if __name__ == "__main__":
    raise SystemExit(main())
