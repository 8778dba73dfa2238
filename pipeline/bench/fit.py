"""``pipeline bench fit``: calibration of the spreading-law intervals.

Draws many synthetic tables from known, randomly chosen parameters
(:func:`pipeline.fit.synthetic.random_truth`: a in [0.15, 0.6], n in
[0.4, 0.6], 2 to 6 series, 5 to 40 points per series, noise 0.02 to 0.3 mm),
fits each, and counts how often the 95 % intervals contain the truth, for the
stage's interval method and, in the same run on the same fits, for plain Wald
intervals (estimate +- 1.96 stderr).  Target: 95 % +- 3 % for a, n and Delta0.

Writes reports/bench/fit.md and fit.csv.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.fit.data import prepare_data
from pipeline.fit.estimate import FitSettings, estimate
from pipeline.fit.synthetic import random_truth, synthetic_table, true_values
from pipeline.outputs import write_text
from pipeline.progress import progress

SMALL = {"series_range": (2, 3), "points_range": (5, 6)}
#: name -> (settings, table options, options of random_truth, in the target?)
CONFIGS = {
    "fixed-n, unweighted": (FitSettings(), {}, {"exponent": 0.5}, True),
    "free-n, unweighted": (FitSettings(free_exponent=True), {}, {}, True),
    "free-n, weighted (heteroscedastic, spreading_err_mm)": (
        FitSettings(free_exponent=True), {"heteroscedastic": True, "with_errors": True}, {}, True),
    "free-n, errors in U (2 %) + spreading_err_mm, effective variance": (
        FitSettings(free_exponent=True), {"velocity_rel_err": 0.02, "with_errors": True}, {}, True),
    "small tables (2-3 series x 5-6 points), fixed-n": (FitSettings(), {}, {"exponent": 0.5, **SMALL}, True),
    "small tables (2-3 series x 5-6 points), free-n": (FitSettings(free_exponent=True), {}, SMALL, True),
    "robust, free-n, 5 % outliers of +1 to +1.5 mm": (
        FitSettings(free_exponent=True, robust=True), {"outlier_fraction": 0.05, "outlier_mm": 1.0}, {}, True),
    "robust, fixed-n, clean data": (FitSettings(robust=True), {}, {"exponent": 0.5}, True),
}
TARGET = 0.95
TOLERANCE = 0.03


def run(n_datasets: int, seed: int, configs=None) -> tuple[pd.DataFrame, dict]:
    """Fit ``n_datasets`` tables per configuration; one row per (config, parameter group, method)."""
    rows = []
    timing = {}
    for ci, (cname, (settings, opts, truth_opts, in_target)) in enumerate((configs or CONFIGS).items()):
        rng = np.random.default_rng([seed, ci])
        hits = {}
        widths = {}
        t_fit = 0.0
        failures = 0
        bar = progress(total=n_datasets, desc=f"bench fit: {cname}", unit="fit")
        for _ in range(n_datasets):
            truth = random_truth(rng, **truth_opts)
            df = synthetic_table(truth, rng, **opts)
            t0 = time.perf_counter()
            try:
                est = estimate(prepare_data(df), settings)
            except Exception:
                failures += 1
                bar.update(1)
                continue
            t_fit += time.perf_counter() - t0
            tv = true_values(truth, settings.free_exponent)
            for j, name in enumerate(est.names):
                group = ("Delta0 (all)" if name.startswith("delta0") else name)
                keys = [group]
                if name.startswith("delta0"):
                    keys.append(f"Delta0 (series {j + 1} of K)")
                for method, ci_arr in (("interval method", est.ci), ("Wald", est.wald)):
                    lo, hi = ci_arr[j]
                    cov = bool(lo <= tv[j] <= hi)
                    for key in keys:
                        hits.setdefault((key, method), []).append(cov)
                        widths.setdefault((key, method), []).append(hi - lo)
            bar.update(1)
        bar.close()
        timing[cname] = (t_fit, n_datasets - failures, failures)
        method_name = ("Student-t on the M-estimator covariance" if settings.robust else
                       "profile likelihood (F threshold)" if settings.free_exponent else
                       "Student-t on the covariance")
        for (key, method), h in hits.items():
            h = np.array(h)
            p = h.mean()
            rows.append({"config": cname, "parameter": key,
                         "method": method_name if method == "interval method" else "Wald (+-1.96 stderr)",
                         "role": method, "intervals": h.size, "coverage": p,
                         "coverage_se": np.sqrt(TARGET * (1 - TARGET) / h.size),
                         "mean_width": float(np.mean(widths[(key, method)])),
                         "in_target": in_target, "within_target": bool(abs(p - TARGET) <= TOLERANCE)})
    return pd.DataFrame(rows), timing


def _markdown(df: pd.DataFrame, timing: dict, n_datasets: int, seed: int, wall: float) -> str:
    lines = ["# Fit benchmark: calibration of the 95 % intervals", "",
             f"{n_datasets} synthetic datasets per configuration (seed {seed}); parameters drawn at random per "
             "dataset: a in [0.15, 0.6], n in [0.4, 0.6] (0.5 for fixed-n), 2-6 series, 5-40 points per series, "
             "Gaussian noise 0.02-0.3 mm (log-uniform), U in [0.3, 3] m/s. Target coverage 95 % +- 3 %. "
             "The Wald intervals (estimate +- 1.96 stderr from the same covariance) are measured on the same fits.",
             "", f"Total wall time {wall:.1f} s.", "",
             "## Summary: coverage of the interval method (Wald in brackets)", "",
             "| configuration | prefactor a | exponent n | Delta0 (all series) | target met |", "|---|---|---|---|---|"]
    for cname in timing:
        sub = df[df["config"] == cname]
        cells = []
        met = True
        for par in ("prefactor", "exponent", "Delta0 (all)"):
            m = sub[(sub["parameter"] == par) & (sub["role"] == "interval method")]
            w = sub[(sub["parameter"] == par) & (sub["role"] == "Wald")]
            if len(m):
                cells.append(f"{100 * m['coverage'].iloc[0]:.1f} % ({100 * w['coverage'].iloc[0]:.1f} %)")
                met &= bool(m["within_target"].iloc[0])
            else:
                cells.append("fixed")
        in_t = bool(sub["in_target"].iloc[0]) if len(sub) else False
        lines.append(f"| {cname} | " + " | ".join(cells) + f" | {('yes' if met else 'NO') if in_t else 'n/a'} |")
    lines.append("")
    for cname, (t_fit, ok, fail) in timing.items():
        lines.append(f"## {cname}")
        lines.append("")
        lines.append(f"{ok} fits, {fail} failed; fitting time {t_fit:.2f} s ({1e3 * t_fit / max(ok, 1):.2f} ms per "
                     "dataset, intervals included).")
        lines.append("")
        lines.append("| parameter | method | intervals | coverage | target met | mean width |")
        lines.append("|---|---|---|---|---|---|")
        sub = df[df["config"] == cname].copy()
        order = {"prefactor": 0, "exponent": 1, "Delta0 (all)": 2}
        sub["_o"] = [order.get(p, 3) for p in sub["parameter"]]
        sub = sub.sort_values(["_o", "parameter", "role"], kind="stable")
        for _, r in sub.iterrows():
            if "series" in r["parameter"]:    # fewer intervals: show the sampling error instead of a verdict
                verdict = f"(SE {100 * np.sqrt(0.95 * 0.05 / r['intervals']):.1f} %)"
            else:
                verdict = "yes" if r["within_target"] else "NO"
            lines.append(f"| {r['parameter']} | {r['method']} | {r['intervals']} | {100 * r['coverage']:.1f} % "
                         f"| {verdict} | {r['mean_width']:.4g} |")
        lines.append("")
    main_rows = df[(df["role"] == "interval method") & ~df["parameter"].str.contains("series") & df["in_target"]]
    ok = bool(main_rows["within_target"].all())
    lines.append(f"Interval method within 95 % +- 3 % for a, n and Delta0 (all) in every configuration of the target: "
                 f"**{'yes' if ok else 'NO'}**. Binomial standard error of a coverage at 95 % over "
                 f"{n_datasets} datasets: {100 * np.sqrt(0.95 * 0.05 / n_datasets):.1f} %.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="pipeline bench fit", description=__doc__.split("\n\n")[0])
    p.add_argument("--datasets", type=int, default=500, help="datasets per configuration (default 500)")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--out", default="reports/bench", help="folder of fit.md and fit.csv")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    df, timing = run(args.datasets, args.seed)
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "fit.csv", df.to_csv(index=False))
    md = _markdown(df, timing, args.datasets, args.seed, wall)
    write_text(out / "fit.md", md)
    print(md)
    return 0
