"""``pipeline bench NAME [options]``: run one benchmark.

Each benchmark is a module ``pipeline.bench.NAME`` with ``main(argv) -> int``
that parses its own options and writes its results under ``reports/bench/``.
"""

from __future__ import annotations

import argparse
import importlib

from pipeline.errors import ParameterError

BENCHMARKS = ("sim", "stability", "track", "fit", "io")


def _run(args) -> int:
    if args.name not in BENCHMARKS:
        raise ParameterError(f"unknown benchmark {args.name!r}; choose one of {', '.join(BENCHMARKS)}")
    module = importlib.import_module(f"pipeline.bench.{args.name}")
    return int(module.main(args.options) or 0)


def register(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark (results in reports/bench/)",
                       description="Benchmarks: " + ", ".join(BENCHMARKS))
    p.add_argument("name", help="which benchmark: " + ", ".join(BENCHMARKS))
    p.add_argument("options", nargs=argparse.REMAINDER, help="options passed to the benchmark")
    p.set_defaults(func=_run)
