"""``pipeline fit DATA.csv --out DIR [--free-exponent] [--robust]``."""

from __future__ import annotations

import sys


def _fit(args) -> int:
    from pipeline.fit.api import fit_spreading_law
    from pipeline.outputs import atomic_output_dir

    res = fit_spreading_law(args.data, free_exponent=args.free_exponent, robust=args.robust,
                            absolute_sigma=args.absolute_sigma, exponent=args.exponent)
    with atomic_output_dir(args.out) as d:
        res.write(d)
    for w in res.warnings:
        print(f"pipeline fit: warning: {w}", file=sys.stderr)
    a = res.to_dict()
    pre = a["prefactor"]
    print(f"prefactor a = {pre['value']:.4g} +- {pre['stderr']:.2g}  (95 %: {pre['ci95'][0]:.4g} .. "
          f"{pre['ci95'][1]:.4g})")
    e = a["exponent"]
    if e["fixed"]:
        print(f"exponent n = {e['value']:g} (fixed)")
    else:
        print(f"exponent n = {e['value']:.4g} +- {e['stderr']:.2g}  (95 %: {e['ci95'][0]:.4g} .. {e['ci95'][1]:.4g})")
    for k, v in a["delta0_mm"].items():
        print(f"Delta0[{k}] = {v['value']:.4g} +- {v['stderr']:.2g} mm")
    print(f"{res.n_points} points, residual RMS {res.residual_rms_mm:.3g} mm; intervals: {res.interval_method}")
    print(f"wrote {args.out}/fit.json, report.txt, points.csv, collapse.png, residuals.png")
    return 0


def register(sub) -> None:
    p = sub.add_parser("fit", help="fit the spreading law (Delta - Delta0)/2R = a We^n",
                       description="Fit (Delta - Delta0_k)/2R = a We^n to a table of drops (contracts.md); "
                                   "writes fit.json, report.txt, points.csv, collapse.png, residuals.png.")
    p.add_argument("data", help="CSV: radius_mm, spreading_mm, velocity_m_s or weber; optional series, "
                                "liquid_density_kg_m3, surface_tension_n_m, spreading_err_mm, velocity_err_m_s, "
                                "radius_err_mm")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--free-exponent", action="store_true", help="fit the exponent n (default: fixed)")
    p.add_argument("--exponent", type=float, default=0.5, help="value of the fixed exponent (default 0.5)")
    p.add_argument("--robust", action="store_true", help="down-weight outliers (Huber then Tukey bisquare)")
    p.add_argument("--absolute-sigma", action="store_true",
                   help="take the uncertainty columns as absolute (no rescaling by the reduced chi-square)")
    p.set_defaults(func=_fit)
