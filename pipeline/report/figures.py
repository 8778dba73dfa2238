"""Figures of the report, each a function from tables/arrays to PNG bytes."""

from __future__ import annotations

import io
import math
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

STATE_COLOURS = {"open": "#1f77b4", "encapsulated": "#d62728"}
STATE_MARKERS = {"open": "o", "encapsulated": "s"}
DPI = 90


def to_png(fig) -> bytes:
    """Render a matplotlib figure to PNG bytes and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _legend(ax, **kw) -> None:
    """A legend only when something is labelled."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def collapse_plot(data: pd.DataFrame, fit: dict) -> bytes:
    """(Delta - Delta0) / 2R against We, each series with its Delta0, and the fitted law.

    Parameters
    ----------
    data : DataFrame
        Columns ``radius_mm``, ``spreading_mm``, ``velocity_m_s``, ``series``,
        optional ``liquid_density_kg_m3``, ``surface_tension_n_m``.
    fit : dict
        fit.json content.
    """
    a = _num(fit["prefactor"]["value"])
    n = _num(fit["exponent"]["value"] if isinstance(fit.get("exponent"), dict) else fit.get("exponent", 0.5))
    d0 = {str(k): _num(v["value"]) for k, v in (fit.get("delta0_mm") or {}).items()}
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    rho = data.get("liquid_density_kg_m3", pd.Series(998.0, index=data.index)).astype(float)
    gam = data.get("surface_tension_n_m", pd.Series(0.072, index=data.index)).astype(float)
    we = rho * data["velocity_m_s"].astype(float) ** 2 * data["radius_mm"].astype(float) * 1e-3 / gam
    markers = "^osDv<>p*h"
    for i, (name, g) in enumerate(data.groupby(data["series"].astype(str))):
        if name not in d0:
            continue
        y = (g["spreading_mm"].astype(float) - d0[name]) / (2 * g["radius_mm"].astype(float))
        ax.plot(we[g.index], y, markers[i % len(markers)], label=f"{name} (Delta0 = {d0[name]:.2f} mm)", ms=6)
    if len(we):
        w = np.linspace(max(we.min() * 0.8, 1e-3), we.max() * 1.1, 100)
        ax.plot(w, a * w ** n, "k-", label=f"{a:.3f} We^{n:.2f}")
    ax.set_xlabel("We = rho U^2 R / gamma")
    ax.set_ylabel("(Delta - Delta0) / 2R")
    _legend(ax, fontsize=7)
    ax.grid(alpha=0.3)
    return to_png(fig)


def phase_diagram(sweep: pd.DataFrame | None, experiments: pd.DataFrame, area: float | None = None,
                  threshold: float = 0.9) -> bytes:
    """Predicted open / encapsulated regions in (Delta / l_ec, L / l_ec) with the recordings on top.

    Parameters
    ----------
    sweep : DataFrame or None
        Columns ``spreading``, ``length``, ``final_state`` (dimensionless grid runs).
    experiments : DataFrame
        experiments.csv; uses ``spreading_measured_over_l_ec``, ``length_over_l_ec``,
        ``final_state_observed``, ``final_state_predicted``.
    """
    ex = experiments
    lengths = pd.to_numeric(sweep["length"], errors="coerce") if sweep is not None and len(sweep) else None
    if lengths is not None and np.ptp(lengths) <= 1e-9 * abs(lengths.mean()) + 1e-12:
        return _phase_line(sweep, ex, float(lengths.mean()), area, threshold)
    fig, ax = plt.subplots(figsize=(5.4, 4.0))
    if sweep is not None and len(sweep):
        for st, g in sweep.groupby("final_state"):
            ax.scatter(g["spreading"], g["length"], marker=STATE_MARKERS.get(st, "x"), s=90, alpha=0.25,
                       color=STATE_COLOURS.get(st, "grey"), label=f"simulated: {st}")
    if len(ex) and "length_over_l_ec" in ex:
        for st, g in ex.groupby(ex["final_state_observed"].astype(str)):
            x = g["spreading_measured_over_l_ec"].astype(float)
            y = g["length_over_l_ec"].astype(float)
            ok = np.isfinite(x) & np.isfinite(y)
            if not ok.any():
                continue
            ax.scatter(x[ok], y[ok], marker=STATE_MARKERS.get(st, "x"), s=40, edgecolor="k",
                       color=STATE_COLOURS.get(st, "grey"), label=f"observed: {st}", zorder=3)
            for _, r in g[ok].iterrows():
                ax.annotate(str(r["id"]), (r["spreading_measured_over_l_ec"], r["length_over_l_ec"]), fontsize=6,
                            xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("Delta / l_ec")
    ax.set_ylabel("L / l_ec")
    if area is not None:
        ax.set_title(f"grid at A / l_ec^2 = {area:.3g}", fontsize=9)
    _legend(ax, fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return to_png(fig)


def _phase_line(sweep: pd.DataFrame, ex: pd.DataFrame, length: float, area: float | None,
                threshold: float = 0.9) -> bytes:
    """One strip length: simulated encapsulation against Delta / l_ec, the recordings on it."""
    fig, ax = plt.subplots(figsize=(5.4, 3.8))
    g = sweep.sort_values("spreading")
    ax.plot(g["spreading"], g["encapsulation"], "-", color="grey", lw=1)
    for st, gg in g.groupby("final_state"):
        ax.scatter(gg["spreading"], gg["encapsulation"], marker=STATE_MARKERS.get(st, "x"), s=60, alpha=0.35,
                   color=STATE_COLOURS.get(st, "grey"), label=f"simulated grid: {st}")
    ax.axhline(threshold, color="k", ls=":", lw=1, label="encapsulation threshold")
    ycol = "encapsulation_observed" if "encapsulation_observed" in ex else "encapsulation_predicted"
    scol = "final_state_observed"
    if len(ex) and ycol in ex:
        for st, gg in ex.groupby(ex[scol].astype(str)):
            x = pd.to_numeric(gg["spreading_measured_over_l_ec"], errors="coerce")
            y = pd.to_numeric(gg[ycol], errors="coerce")
            ok = np.isfinite(x) & np.isfinite(y)
            if ok.any():
                ax.scatter(x[ok], y[ok], marker=STATE_MARKERS.get(st, "x"), s=40, edgecolor="k", zorder=3,
                           color=STATE_COLOURS.get(st, "grey"), label=f"recordings, observed {st}")
                for (_, r), xx, yy in zip(gg[ok].iterrows(), x[ok], y[ok]):
                    ax.annotate(str(r["id"]), (xx, yy), fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("Delta / l_ec (recordings: measured Delta)")
    ax.set_ylabel("encapsulation (grid: simulated; recordings: tracked shape)")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"L / l_ec = {length:.3g}" + (f", A / l_ec^2 = {area:.3g}" if area is not None else ""), fontsize=9)
    _legend(ax, fontsize=6, loc="lower right")
    ax.grid(alpha=0.3)
    return to_png(fig)


def delta_scatter(experiments: pd.DataFrame) -> bytes:
    """Predicted Delta (with its standard error) against measured Delta, with y = x."""
    ex = experiments
    fig, ax = plt.subplots(figsize=(4.4, 4.0))
    x = ex["spreading_measured_mm"].astype(float)
    y = ex["spreading_predicted_mm"].astype(float)
    e = ex.get("spreading_predicted_stderr_mm", pd.Series(np.nan, index=ex.index)).astype(float)
    ok = np.isfinite(x) & np.isfinite(y)
    ax.errorbar(x[ok], y[ok], yerr=np.nan_to_num(e[ok]), fmt="o", capsize=3)
    for _, r in ex[ok].iterrows():
        ax.annotate(str(r["id"]), (r["spreading_measured_mm"], r["spreading_predicted_mm"]), fontsize=6,
                    xytext=(3, 3), textcoords="offset points")
    if ok.any():
        lo, hi = float(min(x[ok].min(), y[ok].min())), float(max(x[ok].max(), y[ok].max()))
        pad = 0.05 * (hi - lo + 1e-9)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k--", lw=1, label="y = x")
        _legend(ax, fontsize=7)
    ax.set_xlabel("Delta measured (mm)")
    ax.set_ylabel("Delta predicted (mm)")
    ax.grid(alpha=0.3)
    return to_png(fig)


def error_budget(experiments: pd.DataFrame) -> bytes:
    """Per recording: numerical error (coarse and nominal, vs fine) beside the experiment-simulation shape error."""
    ex = experiments[np.isfinite(experiments["shape_error"].astype(float))]
    fig, ax = plt.subplots(figsize=(max(4.5, 0.55 * len(ex) + 2), 3.6))
    idx = np.arange(len(ex))
    wdt = 0.27
    cols = [("shape_error", "experiment - simulation", "#444444"),
            ("numerical_error_coarse", "numerical: coarse vs fine", "#ff7f0e"),
            ("numerical_error", "numerical: nominal vs fine", "#2ca02c")]
    for k, (c, lab, colr) in enumerate(cols):
        if c not in ex:
            continue
        v = ex[c].astype(float).to_numpy()
        v = np.where(np.isfinite(v) & (v > 0), v, np.nan)
        ax.bar(idx + (k - 1) * wdt, v, wdt, label=lab, color=colr)
    ax.set_yscale("log")
    ax.set_xticks(idx)
    ax.set_xticklabels(ex["id"].astype(str), rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("shape error / L")
    _legend(ax, fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    return to_png(fig)


def work_precision(points: pd.DataFrame) -> bytes:
    """Numerical error of the final shape against wall time, per recording (coarse, nominal runs vs fine).

    Parameters
    ----------
    points : DataFrame
        Columns ``id``, ``run``, ``wall_time_s``, ``error``.
    """
    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    for rid, g in points.groupby("id"):
        g = g.sort_values("wall_time_s")
        ok = np.isfinite(g["error"]) & (g["error"] > 0)
        ax.plot(g["wall_time_s"][ok], g["error"][ok], "o-", ms=4, label=str(rid))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time of the run (s)")
    ax.set_ylabel("final-shape error vs fine run / L")
    if points["id"].nunique() <= 12:
        _legend(ax, fontsize=6)
    ax.grid(alpha=0.3, which="both")
    return to_png(fig)


def montage(images: Sequence[np.ndarray], titles: Sequence[str]) -> bytes:
    """Frames side by side (grey images, any dtype)."""
    fig, axes = plt.subplots(1, len(images), figsize=(3.0 * len(images), 2.4))
    axes = np.atleast_1d(axes)
    for ax, img, t in zip(axes, images, titles):
        ax.imshow(img, cmap="gray", interpolation="nearest")
        ax.set_title(t, fontsize=8)
        ax.axis("off")
    return to_png(fig)


def centerline_on_image(img: np.ndarray, x_px: np.ndarray, y_px: np.ndarray, title: str) -> bytes:
    """Tracked centreline (pixel coordinates, row index down) drawn over the frame."""
    fig, ax = plt.subplots(figsize=(5.0, 2.6))
    ax.imshow(img, cmap="gray", interpolation="nearest")
    ax.plot(x_px, y_px, "-", color="#00e0ff", lw=1.2)
    ax.set_title(title, fontsize=8)
    ax.axis("off")
    return to_png(fig)


def shapes(curves: Sequence[tuple[np.ndarray, str, str]], title: str) -> bytes:
    """Centrelines in mm: (xz array (n, 2), label, matplotlib style) each."""
    fig, ax = plt.subplots(figsize=(5.0, 2.8))
    for xz, lab, style in curves:
        xz = np.asarray(xz, dtype=float)
        if xz.size:
            ax.plot(xz[:, 0], xz[:, 1], style, label=lab, lw=1.4, ms=2)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title(title, fontsize=8)
    _legend(ax, fontsize=6, loc="best")
    ax.grid(alpha=0.3)
    return to_png(fig)


def overlays(groups: Sequence[tuple[str, np.ndarray, np.ndarray]]) -> bytes:
    """Observed and predicted centrelines at matching times: (title, observed (n,2), predicted (m,2)) each."""
    k = len(groups)
    fig, axes = plt.subplots(1, k, figsize=(2.6 * k, 2.4), squeeze=False)
    for ax, (t, o, p) in zip(axes[0], groups):
        ax.plot(o[:, 0], o[:, 1], "k.", ms=2, label="tracked")
        ax.plot(p[:, 0], p[:, 1], "-", color="#d62728", lw=1.2, label="simulated")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(t, fontsize=7)
        ax.tick_params(labelsize=6)
    _legend(axes[0][0], fontsize=6)
    return to_png(fig)


def delta_time(t_ms: np.ndarray, delta_mm: np.ndarray, predicted: float, stderr: float | None,
               impact_ms: float | None) -> bytes:
    """Measured wet length Delta(t) with the predicted Delta (and its +- stderr band)."""
    fig, ax = plt.subplots(figsize=(4.6, 2.8))
    ok = np.isfinite(delta_mm)
    ax.plot(t_ms[ok], delta_mm[ok], "k.-", ms=3, lw=0.8, label="measured")
    if predicted is not None and math.isfinite(predicted):
        ax.axhline(predicted, color="#d62728", label=f"predicted {predicted:.2f} mm")
        if stderr is not None and math.isfinite(stderr):
            ax.axhspan(predicted - stderr, predicted + stderr, color="#d62728", alpha=0.15)
    if impact_ms is not None and math.isfinite(impact_ms):
        ax.axvline(impact_ms, color="grey", ls=":", label="impact")
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("Delta (mm)")
    _legend(ax, fontsize=6)
    ax.grid(alpha=0.3)
    return to_png(fig)
