"""Subcommands of the sim stage: ``pipeline simulate`` and ``pipeline equilibria``."""

from __future__ import annotations


def _simulate(args) -> int:
    from pipeline.sim import Scene, simulate, write_outputs

    scene = Scene.from_toml(args.scene)
    if args.tolerance is not None or args.segments is not None:
        kw = {}
        if args.tolerance is not None:
            kw["run"] = scene.run.__class__(**{**scene.run.__dict__, "tolerance": args.tolerance})
        if args.segments is not None:
            kw["strip"] = scene.strip.__class__(**{**scene.strip.__dict__, "segments": args.segments})
        scene = scene.replace(**kw)
    res = simulate(scene, progress=True)
    write_outputs(res, args.out)
    drift = "" if res.energy_drift is None else f", energy drift {res.energy_drift:.2e}"
    print(f"{scene.name}: {res.final_state} (encapsulation {res.encapsulation:.3f}), {res.steps} steps in "
          f"{res.wall_time_s:.2f} s{drift}; events: {len(res.events)}; wrote {args.out}")
    for e in res.events:
        print(f"  event: {e}")
    return 0


def _equilibria(args) -> int:
    import importlib

    mod = importlib.import_module("pipeline.sim.equilibria")
    return int(mod.cli_main(args) or 0)


def register(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a dimensionless scene (TOML) of a strip and a drop",
                       description="Simulate the dynamic elastica coupled to a quasi-static drop. "
                                   "Writes summary.json, final_centerline.csv, trajectory.npz/.csv.")
    p.add_argument("scene", help="scene file (TOML, contracts.md layout)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--tolerance", type=float, default=None, help="override run.tolerance")
    p.add_argument("--segments", type=int, default=None, help="override strip.segments")
    p.set_defaults(func=_simulate)

    q = sub.add_parser("equilibria", help="branches of static equilibria versus the spreading",
                       description="Equilibrium branches of the strip and drop versus Delta.")
    q.add_argument("--length", type=float, required=True, help="L / l_ec")
    q.add_argument("--area", type=float, required=True, help="A / l_ec^2")
    q.add_argument("--spreading", required=True, help="LO:HI range of Delta / l_ec")
    q.add_argument("--out", required=True, help="output folder")
    q.add_argument("--gravity", type=float, default=0.0, help="G = mu g l_ec^3 / B")
    q.add_argument("--support", action="store_true", help="rigid support at z = 0")
    q.add_argument("--segments", type=int, default=None, help="segments of the discrete strip (default 60)")
    q.add_argument("--no-dynamic", action="store_true", help="do not seed the branches with dynamic runs")
    q.set_defaults(func=_equilibria)

