"""Subcommands of the bridge stage: ``run``, ``demo``, ``sweep`` (docs/bridge.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _add_executor(p) -> None:
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="local worker processes (default: CPU count; 1 runs in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on a Dask distributed cluster at ADDRESS (e.g. tcp://host:8786)")


def _add_settings(p) -> None:
    from pipeline.bridge.scene import AREA_RULES, BridgeSettings
    d = BridgeSettings()
    p.add_argument("--area-rule", choices=sorted(AREA_RULES), default=d.area_rule,
                   help="drop area from the measured radius: disk = pi R^2 (default), half-disk = pi R^2 / 2")
    p.add_argument("--segments", type=_positive_int, default=d.segments,
                   help=f"strip segments of the nominal run (default {d.segments}; coarse/fine use half/double)")
    p.add_argument("--drag", type=float, default=d.drag,
                   help="drag c l_ec^2 / sqrt(mu B) (default: the seed's 1.04 read as 1.04 (l_ec / L)^2, see "
                        "docs/bridge.md)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time in tau (default: the recording's time after impact, "
                        f"clipped to [{d.min_duration_tau:g}, {d.max_duration_tau:g}])")
    p.add_argument("--sigma", type=float, default=d.sensitivity_sigma,
                   help="sensitivity runs at Delta +- SIGMA x its uncertainty (law stderr and scatter; 0: none; default 1)")
    p.add_argument("--no-numerics", action="store_true", help="skip the coarse and fine runs")
    p.add_argument("--sweep", type=int, default=0, metavar="N",
                   help="also simulate an N-point Delta grid at the recordings' median parameters for the phase "
                        "diagram (default 0: none)")


def _settings(args):
    from pipeline.bridge.scene import BridgeSettings
    return BridgeSettings(area_rule=args.area_rule, segments=args.segments, drag=args.drag,
                          duration_tau=args.duration, sensitivity_sigma=args.sigma, numerics=not args.no_numerics)


def _print_result(res) -> None:
    ex = res.experiments
    n_ok = int((ex["status"] == "ok").sum())
    print(f"{n_ok}/{len(ex)} recordings ok ({res.n_cached} from the cache) in {res.wall_time_s:.1f} s")
    for _, r in ex[ex["status"] != "ok"].iterrows():
        print(f"  {r['id']}: {r['status']}", file=sys.stderr)
    print(f"table:  {res.out / 'experiments.csv'}")
    print(f"report: {(res.out / 'report' / 'index.html').resolve()}")


def _run(args) -> int:
    from pipeline.bridge.batch import run_manifest
    from pipeline.bridge.executors import make_executor
    ex = make_executor(args.workers, args.scheduler)
    try:
        res = run_manifest(args.manifest, args.out, law=args.law, settings=_settings(args), executor=ex,
                           sweep="auto" if args.sweep else None, sweep_points=args.sweep)
    finally:
        ex.close()
    _print_result(res)
    return res.exit_code


def _demo(args) -> int:
    from pipeline.bridge.demo import run_demo
    return run_demo(out=args.out, workers=args.workers, scheduler=args.scheduler)


def _sweep(args) -> int:
    import pandas as pd

    from pipeline.bridge.executors import make_executor
    from pipeline.bridge.sweep import run_sweep
    experiments = None
    if args.run:
        p = Path(args.run) / "experiments.csv"
        if not p.is_file():
            from pipeline.errors import InputError
            raise InputError("no experiments.csv (give the folder of a pipeline run)", source=str(args.run))
        experiments = pd.read_csv(p)
    ex = make_executor(args.workers, args.scheduler)
    try:
        df = run_sweep(args.out, spreading=args.spreading, length=args.length, area=args.area,
                       gravity=args.gravity, support=args.support, drag=args.drag, duration=args.duration,
                       segments=args.segments, executor=ex, experiments=experiments)
    finally:
        ex.close()
    n_bad = int((df["status"] != "ok").sum())
    counts = df["final_state"].value_counts().to_dict()
    print(f"{len(df)} grid points: " + ", ".join(f"{k} {v}" for k, v in counts.items())
          + (f", {n_bad} failed" if n_bad else ""))
    print(f"phase diagram: {(Path(args.out) / 'phase_diagram.png').resolve()}")
    return 1 if n_bad else 0


def register(sub) -> None:
    p = sub.add_parser("run", help="track, fit, simulate and compare every recording of a manifest",
                       description="One manifest row per recording (id, video relative to the manifest, metadata "
                                   "keys). Writes DIR/experiments.csv, DIR/fit.json, DIR/report/index.html and "
                                   "DIR/recordings/<id>/. Reruns skip finished recordings. Exit 1 if some failed.")
    p.add_argument("manifest", help="manifest CSV")
    p.add_argument("--out", required=True, help="output folder DIR")
    p.add_argument("--law", default=None, metavar="FIT.json", help="use this spreading law instead of fitting")
    _add_executor(p)
    _add_settings(p)
    p.set_defaults(func=_run)

    p = sub.add_parser("demo", help="run the whole chain on the bundled data/demo and write reports/demo/")
    p.add_argument("--out", default="reports/demo", help="output folder (default reports/demo)")
    _add_executor(p)
    p.set_defaults(func=_demo)

    p = sub.add_parser("sweep", help="simulate a grid of Delta/l_ec by L/l_ec and draw the phase diagram")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--spreading", default="1.5:5:8", help="Delta / l_ec as LO:HI:N (default 1.5:5:8)")
    p.add_argument("--length", default="4.6", help="L / l_ec as LO:HI:N or one value (default 4.6)")
    p.add_argument("--area", type=float, default=1.5, help="A / l_ec^2 (default 1.5)")
    p.add_argument("--gravity", type=float, default=0.0, help="G = mu g l_ec^3 / B (default 0: no weight)")
    p.add_argument("--support", action="store_true", help="rigid support at z = 0")
    p.add_argument("--drag", type=float, default=None,
                   help="drag c l_ec^2 / sqrt(mu B) (default: 1.04 (l_ec / L)^2 at each L, see docs/bridge.md)")
    p.add_argument("--duration", type=float, default=8.4, help="simulated time in tau (default 8.4)")
    p.add_argument("--segments", type=_positive_int, default=40, help="strip segments (default 40)")
    p.add_argument("--run", default=None, metavar="RUNDIR", help="place the recordings of this pipeline run")
    _add_executor(p)
    p.set_defaults(func=_sweep)
