"""Build DIR/report/ (index.html + CSV tables) from a run folder.

Reads what ``pipeline run`` wrote: experiments.csv, fit.json (+ fit/data.csv),
warnings.csv, recordings/<id>/{track/, simulation/, comparison.json},
sweep/sweep.csv; embeds reports/bench/work_precision.png when present.
Every figure that cannot be drawn is replaced by a line saying why, and that
line is also listed with the warnings.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from pipeline.errors import MeasurementError
from pipeline.outputs import atomic_output_dir
from pipeline.report import figures as F
from pipeline.report.figures import _num
from pipeline.report.overlay import estimate_origin_px, mm_to_px
from pipeline.report.html import esc, fmt, img, page, table

REPO_ROOT = Path(__file__).resolve().parents[2]


def _read_json(p: Path) -> dict | None:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def _read_csv(p: Path) -> pd.DataFrame | None:
    try:
        return pd.read_csv(p)
    except (OSError, ValueError, pd.errors.EmptyDataError):
        return None


class _Page:
    """Collects sections, figures and the problems met while drawing."""

    def __init__(self):
        self.sections: list[str] = []
        self.problems: list[dict] = []
        self.n_figures = 0

    def figure(self, alt: str, draw: Callable[[], bytes], where: str = "") -> str:
        try:
            png = draw()
        except Exception as exc:  # a figure that cannot be drawn must not lose the report
            msg = f"figure '{alt}' not drawn: {type(exc).__name__}: {exc}"
            self.problems.append({"id": where, "stage": "report", "message": msg})
            return f'<p class="bad">{esc(msg)}</p>'
        self.n_figures += 1
        return img(png, alt)


def bench_work_precision() -> Path | None:
    """reports/bench/work_precision.png of ``pipeline bench sim --peer``, if it exists."""
    for base in (Path.cwd(), REPO_ROOT):
        p = base / "reports" / "bench" / "work_precision.png"
        if p.is_file():
            return p
    return None


def _fit_table(fit: dict) -> pd.DataFrame:
    rows = []

    def add(name, e):
        if isinstance(e, dict) and "value" in e:
            ci = e.get("ci95") or [None, None]
            rows.append({"parameter": name, "value": e.get("value"), "stderr": e.get("stderr"),
                         "ci95_lo": ci[0], "ci95_hi": ci[1]})
    add("prefactor a", fit.get("prefactor"))
    exp = fit.get("exponent")
    if isinstance(exp, dict):
        if exp.get("fixed"):
            rows.append({"parameter": "exponent n (fixed)", "value": exp.get("value", 0.5), "stderr": None,
                         "ci95_lo": None, "ci95_hi": None})
        else:
            add("exponent n", exp)
    for k, v in (fit.get("delta0_mm") or {}).items():
        add(f"Delta0 [{k}] (mm)", v)
    return pd.DataFrame(rows, columns=["parameter", "value", "stderr", "ci95_lo", "ci95_hi"])


def _dataset_summary(ex: pd.DataFrame, comps: dict) -> pd.DataFrame:
    def rng(c):
        v = pd.to_numeric(ex.get(c), errors="coerce").dropna() if c in ex else pd.Series(dtype=float)
        return (float(v.min()), float(v.max())) if len(v) else (None, None)
    rows = [{"quantity": "recordings", "min": len(ex), "max": len(ex)},
            {"quantity": "recordings ok", "min": int((ex["status"] == "ok").sum()),
             "max": int((ex["status"] == "ok").sum())}]
    for c, lab in (("drop_radius_mm", "drop radius R (mm)"), ("impact_velocity_m_s", "impact speed U (m/s)"),
                   ("weber", "Weber number We"), ("spreading_measured_mm", "spreading Delta (mm)"),
                   ("l_ec_mm", "l_ec (mm)"), ("tau_ms", "tau (ms)"), ("length_over_l_ec", "L / l_ec"),
                   ("area_over_l_ec2", "A / l_ec^2")):
        lo, hi = rng(c)
        rows.append({"quantity": lab, "min": lo, "max": hi})
    for col, lab in (("final_state_observed", "observed (tracker's rule)"),
                     ("final_state_observed_sim_rule", "observed (simulator's rule)"),
                     ("final_state_predicted", "predicted")):
        if col in ex:
            for st in ("open", "encapsulated"):
                n = int((ex[col] == st).sum())
                rows.append({"quantity": f"{lab}: {st}", "min": n, "max": n})
    return pd.DataFrame(rows)


def _frames_for_montage(video: str, summary: dict, frames: pd.DataFrame):
    from pipeline.io import open_recording
    with open_recording(video) as rec:
        n = len(rec)
        imp = summary.get("impact_frame")
        before = max(0, int(math.floor(float(imp))) - 2) if imp is not None else 0
        sp = pd.to_numeric(frames.get("spreading_mm"), errors="coerce")
        if summary.get("spreading_max_frame") is not None:
            kmax = int(summary["spreading_max_frame"])
        else:
            kmax = int(frames.loc[sp.idxmax(), "frame"]) if sp.notna().any() else n // 2
        picks = [("before impact", before), ("maximal spreading", kmax), ("final", n - 1)]
        images = [(f"{t} (frame {k})", np.asarray(rec.get_frame(k))) for t, k in picks]
        first = np.asarray(rec.get_frame(0))
    return images, first


def _origin(summary: dict, first: np.ndarray, length_mm: float | None) -> tuple[tuple[float, float], str]:
    """The pixel origin: the tracker's ``origin_px`` or the report's own registration of frame 0."""
    if summary.get("origin_px") is not None:
        o = summary["origin_px"]
        return (float(o[0]), float(o[1])), "tracker's origin"
    if not length_mm:
        raise MeasurementError("no origin_px from the tracker and no strip length to register frame 0")
    return estimate_origin_px(first, float(summary["mm_per_px"]), float(length_mm)), "origin registered by the report"


def _card(P: _Page, rid: str, run_dir: Path, row: pd.Series, comp: dict | None) -> str:
    rec = run_dir / "recordings" / rid
    summary = _read_json(rec / "track" / "summary.json") or {}
    frames = _read_csv(rec / "track" / "frames.csv")
    cl = _read_csv(rec / "track" / "centerline.csv")
    status = row.get("status", "")
    head = f'<div class="card"><h3>{esc(rid)} — <span class="{"ok" if status == "ok" else "bad"}">{esc(status)}</span></h3>'
    facts = [("R (mm)", row.get("drop_radius_mm")), ("U (m/s)", row.get("impact_velocity_m_s")),
             ("We", row.get("weber")), ("Delta measured (mm)", row.get("spreading_measured_mm")),
             ("Delta predicted (mm)", row.get("spreading_predicted_mm")),
             ("stderr (mm)", row.get("spreading_predicted_stderr_mm")),
             ("sigma with scatter (mm)", row.get("spreading_prediction_sigma_mm")),
             ("final observed (tracker)", row.get("final_state_observed")),
             ("observed, simulator's rule", row.get("final_state_observed_sim_rule")),
             ("encapsulation observed", row.get("encapsulation_observed")),
             ("encapsulation predicted", row.get("encapsulation_predicted")),
             ("final predicted", row.get("final_state_predicted")),
             ("robust within Delta +- sigma", row.get("prediction_robust")),
             ("shape error", row.get("shape_error")), ("numerical error", row.get("numerical_error"))]
    parts = [head, table(pd.DataFrame([{k: v for k, v in facts}]))]
    if comp and comp.get("sensitivity"):
        sv = comp["sensitivity"]
        flips = len(set(sv["final_state"].values())) > 1
        parts.append(f'<p class="{"bad" if flips else "note"}">Sensitivity: Delta = '
                     + ", ".join(f"{sv['spreading_mm'][k]:.3g} mm -> {sv['final_state'][k]}"
                                 for k in ("minus", "nominal", "plus"))
                     + (" — the prediction FLIPS inside the uncertainty" if flips else " — robust") + "</p>")
    if comp and comp.get("numerics"):
        nm = comp["numerics"]
        parts.append('<p class="note">Numerical error (final shape vs the fine run, over L): coarse '
                     f"{fmt(nm['error_coarse'])} ({nm['segments']['coarse']} segments, "
                     f"{fmt(nm['wall_time_s']['coarse'], 3)} s), nominal {fmt(nm['error_nominal'])} "
                     f"({nm['segments']['nominal']} segments, {fmt(nm['wall_time_s']['nominal'], 3)} s); "
                     f"experiment - simulation {fmt(row.get('shape_error'))}: "
                     + ("the experiment-simulation difference dominates." if
                        _num(row.get("shape_error")) > 3 * _num(nm["error_nominal"]) else
                        "the numerical error is NOT small against the difference.") + "</p>")
    figs = []
    video = (comp or {}).get("video") or str(row.get("video", ""))
    if frames is not None and video:
        try:
            images, first = _frames_for_montage(video, summary, frames)
        except Exception as exc:
            images = None
            P.problems.append({"id": rid, "stage": "report", "message": f"frames not read: {exc}"})
        if images:
            figs.append(P.figure(f"{rid}: frames", lambda: F.montage([i for _, i in images], [t for t, _ in images]),
                                 rid))
            if cl is not None and len(cl):
                f_last = int(cl["frame"].max())
                k_img = images[-1][1]
                c = cl[cl["frame"] == f_last]
                try:
                    length = (comp or {}).get("model", {}).get("length_over_l_ec")
                    length = length * comp["l_ec_mm"] if length else float(cl["s_mm"].max())
                    origin, how = _origin(summary, first, length)
                    px = mm_to_px(c["x_mm"].to_numpy(float), c["z_mm"].to_numpy(float), origin,
                                  float(summary["mm_per_px"]))
                    figs.append(P.figure(f"{rid}: tracked centreline on the final frame",
                                         lambda: F.centerline_on_image(k_img, px[0], px[1],
                                                                       f"tracked centreline, frame {f_last} ({how})"),
                                         rid))
                except (MeasurementError, KeyError, TypeError, ValueError) as exc:
                    P.problems.append({"id": rid, "stage": "report", "message":
                                       f"centreline not drawn over the image: {exc}"})
    if comp is not None and cl is not None:
        pred = _read_csv(rec / "simulation" / "predicted_final_mm.csv")
        f_last = int(cl["frame"].max())
        obs = cl[cl["frame"] == f_last][["x_mm", "z_mm"]].to_numpy(float)
        if pred is not None:
            figs.append(P.figure(f"{rid}: predicted vs observed final shape", lambda: F.shapes(
                [(obs, f"observed (frame {f_last})", "k.-"), (pred[["x_mm", "z_mm"]].to_numpy(float),
                                                              "predicted", "r-")],
                f"final shape, error {fmt(row.get('shape_error'), 3)} L"), rid))
        ov = _read_csv(rec / "simulation" / "overlays.csv")
        if ov is not None and len(ov):
            groups = []
            for (f, t), g in ov.groupby(["frame", "time_tau"], sort=False):
                o = g[g["source"] == "observed"][["x_mm", "z_mm"]].to_numpy(float)
                p = g[g["source"] == "predicted"][["x_mm", "z_mm"]].to_numpy(float)
                groups.append((f"t = {t:.2f} tau (frame {f})", o, p))
            groups.sort(key=lambda g: float(g[0].split()[2]))
            figs.append(P.figure(f"{rid}: overlays at matching times", lambda: F.overlays(groups), rid))
    if frames is not None and "spreading_mm" in frames:
        t_ms = frames["time_s"].to_numpy(float) * 1e3
        d = pd.to_numeric(frames["spreading_mm"], errors="coerce").to_numpy(float)
        imp = summary.get("impact_time_s")
        figs.append(P.figure(f"{rid}: Delta(t)", lambda: F.delta_time(
            t_ms, d, _num(row.get("spreading_predicted_mm")), _num(row.get("spreading_prediction_sigma_mm")),
            float(imp) * 1e3 if imp is not None else None), rid))
    parts.append('<div class="row">' + "".join(figs) + "</div>")
    if comp and comp.get("warnings"):
        parts.append("<p class='note'>Warnings: " + "; ".join(esc(w.get("message")) for w in comp["warnings"]) + "</p>")
    parts.append("</div>")
    return "".join(parts)




def write_report(run_dir: str | Path, title: str = "Drop impact on elastic strips",
                 wall_time_s: float | None = None, extra_sections: list[str] | None = None) -> Path:
    """Write ``run_dir/report/index.html`` and its CSV tables; returns the HTML path.

    Parameters
    ----------
    run_dir : path
        A ``pipeline run`` output folder (or any folder with experiments.csv).
    title : str
    wall_time_s : float, optional
        Run time shown in the header.
    extra_sections : list of str, optional
        HTML fragments appended before the warnings (e.g. the demo's notes).
    """
    run_dir = Path(run_dir)
    t0 = time.perf_counter()
    P = _Page()
    ex = _read_csv(run_dir / "experiments.csv")
    if ex is None:
        ex = pd.DataFrame(columns=["id", "status", "final_state_observed"])
    fit = _read_json(run_dir / "fit.json")
    fit_data = _read_csv(run_dir / "fit" / "data.csv")
    warnings = _read_csv(run_dir / "warnings.csv")
    warnings = [] if warnings is None else warnings.astype(object).where(warnings.notna(), "").to_dict("records")
    comps = {rid: _read_json(run_dir / "recordings" / str(rid) / "comparison.json") for rid in ex["id"]}
    sweep = _read_csv(run_dir / "sweep" / "sweep.csv")
    sweep_info = _read_json(run_dir / "sweep" / "sweep.json") or {}
    tables: dict[str, pd.DataFrame] = {"experiments": ex}

    # summary -------------------------------------------------------------------
    ds = _dataset_summary(ex, comps)
    tables["dataset_summary"] = ds
    n_bad = int((ex["status"] != "ok").sum())
    head = (f"<p>{len(ex)} recordings, {len(ex) - n_bad} ok, "
            f"<span class='{'bad' if n_bad else 'ok'}'>{n_bad} failed</span>."
            + (f" Run time {wall_time_s:.1f} s." if wall_time_s else "") +
            f" Generated {time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}.</p>")
    P.sections.append("<h2>Data set</h2>" + head + table(ds))
    show = [c for c in ("id", "series", "drop_radius_mm", "impact_velocity_m_s", "weber", "spreading_measured_mm",
                        "spreading_predicted_mm", "spreading_predicted_stderr_mm", "final_state_observed",
                        "final_state_observed_sim_rule", "final_state_predicted", "prediction_robust", "shape_error",
                        "numerical_error", "status")
            if c in ex]
    P.sections.append("<h3>Experiments</h3>" + table(ex[show], status_col="status"))

    # fit -----------------------------------------------------------------------
    sec = ["<h2>Spreading law</h2>"]
    if fit:
        ft = _fit_table(fit)
        tables["fit_parameters"] = ft
        sec.append("<p>(Delta - Delta0(R)) / 2R = a We^n, fitted on "
                   f"{fmt(fit.get('n_points'))} points, residual RMS {fmt(fit.get('residual_rms_mm'))} mm.</p>")
        sec.append(table(ft))
        if fit_data is not None and len(fit_data):
            sec.append(P.figure("spreading collapse", lambda: F.collapse_plot(fit_data, fit)))
        else:
            sec.append("<p class='note'>The law was given (--law); no data of this run to plot.</p>")
    else:
        sec.append("<p class='bad'>No spreading law (see the warnings).</p>")
    if "spreading_predicted_mm" in ex and pd.to_numeric(ex["spreading_predicted_mm"], errors="coerce").notna().any():
        sec.append("<h3>Delta predicted from U against Delta measured</h3>")
        sec.append(P.figure("Delta predicted vs measured", lambda: F.delta_scatter(ex)))
    P.sections.append("".join(sec))

    # phase diagram -----------------------------------------------------------------
    sec = ["<h2>Phase diagram</h2>"]
    if sweep is not None:
        sec.append(f"<p>Simulated final state over a grid of Delta / l_ec and L / l_ec "
                   f"(A / l_ec^2 = {fmt(sweep_info.get('area'))}, G = {fmt(sweep_info.get('gravity'))}, drag "
                   f"{fmt(sweep_info.get('drag'))}, {fmt(sweep_info.get('duration'))} tau); the recordings are "
                   "placed at their measured Delta (each has its own A / l_ec^2).</p>")
        tables["sweep"] = sweep
    else:
        sec.append("<p class='note'>No sweep in this run (pipeline sweep draws the grid); the recordings are "
                   "placed at their measured Delta.</p>")
    if "length_over_l_ec" in ex:
        sec.append(P.figure("phase diagram", lambda: F.phase_diagram(sweep, ex, sweep_info.get("area"),
                                                                    sweep_info.get("encapsulation_threshold", 0.9))))
    P.sections.append("".join(sec))

    # numerical error -------------------------------------------------------------
    sec = ["<h2>Numerical error against run time</h2>",
           "<p>Each recording is simulated at three resolutions (coarse, nominal, fine segments). The numerical "
           "error of a run is the shape error of its final centreline against the fine run's (docs/bridge.md); "
           "it is shown beside the experiment-simulation shape error.</p>"]
    wp, per_rec = [], []
    for rid, c in comps.items():
        if c and c.get("numerics"):
            nm = c["numerics"]
            for run, e in (("coarse", nm["error_coarse"]), ("nominal", nm["error_nominal"]), ("fine", 0.0)):
                wp.append({"id": rid, "run": run, "segments": nm["segments"][run],
                           "wall_time_s": nm["wall_time_s"][run], "error": e,
                           "shape_error_vs_experiment": c.get("shape_error")})
            per_rec.append({"id": rid, "segments coarse/nominal/fine": "/".join(
                str(nm["segments"][k]) for k in ("coarse", "nominal", "fine")),
                "wall s coarse": nm["wall_time_s"]["coarse"], "wall s nominal": nm["wall_time_s"]["nominal"],
                "wall s fine": nm["wall_time_s"]["fine"], "numerical error coarse": nm["error_coarse"],
                "numerical error nominal": nm["error_nominal"], "experiment - simulation": c.get("shape_error"),
                "final states c/n/f": "/".join(nm["final_state"][k] for k in ("coarse", "nominal", "fine")),
                "dominant": "experiment" if _num(c.get("shape_error")) > 3 * _num(nm["error_nominal"])
                else "numerical (not resolved)"})
    wpd = pd.DataFrame(wp, columns=["id", "run", "segments", "wall_time_s", "error", "shape_error_vs_experiment"])
    tables["numerical_error"] = wpd
    has_num = "numerical_error" in ex and pd.to_numeric(ex["numerical_error"], errors="coerce").notna().any()
    row = []
    if has_num:
        row.append(P.figure("error budget", lambda: F.error_budget(ex)))
    if len(wpd):
        sec.append(table(pd.DataFrame(per_rec)))
        row.append(P.figure("per-recording work-precision", lambda: F.work_precision(wpd)))
    if row:
        sec.append("<div class='row'>" + "".join(row) + "</div>")
    else:
        sec.append("<p class='note'>No coarse/fine runs in this run.</p>")
    bench = bench_work_precision()
    if bench is not None:
        sec.append(f"<h3>Simulator work-precision (pipeline bench sim --peer, {esc(bench)})</h3>"
                   + img(bench.read_bytes(), "bench work-precision"))
        P.n_figures += 1
    else:
        sec.append("<p class='note'>reports/bench/work_precision.png not found (run pipeline bench sim --peer).</p>")
    P.sections.append("".join(sec))

    # cards -----------------------------------------------------------------------
    cards = ["<h2>Recordings</h2>"]
    for _, row in ex.iterrows():
        rid = str(row["id"])
        try:
            cards.append(_card(P, rid, run_dir, row, comps.get(rid)))
        except Exception as exc:  # one broken card must not lose the report
            P.problems.append({"id": rid, "stage": "report", "message": f"card not drawn: {type(exc).__name__}: {exc}"})
            cards.append(f"<div class='card'><h3>{esc(rid)}</h3><p class='bad'>card not drawn: {esc(exc)}</p></div>")
    P.sections.append("".join(cards))
    if extra_sections:
        P.sections.extend(extra_sections)

    # warnings ----------------------------------------------------------------------
    allw = warnings + P.problems
    for _, row in ex.iterrows():
        if row["status"] != "ok":
            allw.append({"id": row["id"], "stage": "run", "message": str(row["status"])})
    wdf = pd.DataFrame(allw, columns=["id", "stage", "message"])
    tables["warnings"] = wdf
    P.sections.append(f"<h2>Warnings ({len(wdf)})</h2>" + (table(wdf) if len(wdf) else "<p>None.</p>"))
    P.sections.append("<p class='note'>Tables as CSV beside this page: "
                      + ", ".join(f"{k}.csv" for k in tables) + f". Report built in "
                      f"{time.perf_counter() - t0:.1f} s with {P.n_figures} figures.</p>")

    with atomic_output_dir(run_dir / "report") as tmp:
        (tmp / "index.html").write_text(page(title, P.sections), encoding="utf-8")
        for k, df in tables.items():
            df.to_csv(tmp / f"{k}.csv", index=False)
    return run_dir / "report" / "index.html"
