"""Figures of the fit: the collapse (seed figure 1) and the residuals."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter
from scipy import stats

MARKERS = ("^", "o", "s", "D", "v", "P", "X", "<", ">", "*", "h", "p")


def save_figure(fig: Figure, path: str | os.PathLike) -> None:
    """Save a figure as PNG atomically (temporary name, then rename)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        FigureCanvasAgg(fig)
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def collapse_figure(res) -> Figure:
    """(Delta - Delta0)/2R against We, log-log, one marker per series, fitted line and its 95 % band.

    Points with Delta <= Delta0 (not drawable on log axes) are counted in the legend.
    """
    pts = res.points
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot(111)
    hidden = 0
    for i, name in enumerate(res.series_names):
        p = pts[pts["series"] == name]
        y = p["collapse_y"].to_numpy(float)
        we = p["weber"].to_numpy(float)
        ok = (y > 0) & (we > 0)
        hidden += int((~ok).sum())
        fl = p["flagged"].to_numpy(bool)
        s = res.series[i]
        kw = dict(marker=MARKERS[i % len(MARKERS)], linestyle="none", markersize=5)
        yerr = None
        if np.isfinite(p["sigma_eff_mm"].to_numpy(float)).any():
            yerr = p["sigma_eff_mm"].to_numpy(float)[ok & ~fl] / (2 * p["radius_mm"].to_numpy(float)[ok & ~fl])
        ax.errorbar(we[ok & ~fl], y[ok & ~fl], yerr=yerr, label=f"R = {s['radius_mm']:.3g} mm ({name})",
                    capsize=0, elinewidth=0.6, **kw)
        if (ok & fl).any():
            ax.plot(we[ok & fl], y[ok & fl], color="red", fillstyle="none", **{**kw, "markersize": 9})
    w = pts["weber"].to_numpy(float)
    w = w[w > 0]
    if w.size:
        grid = np.geomspace(w.min() * 0.9, w.max() * 1.1, 200)
        line, se = res.law_band(grid)
        q = float(stats.t.ppf(0.5 + res.confidence / 2, max(res.dof, 1)))
        n_txt = f"{res.exponent:.3g}" + (" (fixed)" if res.exponent_fixed else "")
        ax.plot(grid, line, "k-", lw=1.5, label=f"a We^n, a = {res.prefactor:.3g}, n = {n_txt}")
        lo = np.maximum(line - q * se, line * 1e-3)
        ax.fill_between(grid, lo, line + q * se, color="0.6", alpha=0.4, lw=0,
                        label=f"{res.confidence:.0%} band of the law")
    ax.set_xscale("log")
    ax.set_yscale("log")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    for axis, lim in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        axis.set_major_formatter(plain)
        # label the minor ticks only when the axis spans less than about a decade and a half
        axis.set_minor_formatter(plain if lim[1] / lim[0] < 30 else NullFormatter())
    ax.set_xlabel("We = rho U^2 R / gamma")
    ax.set_ylabel("(Delta - Delta0) / 2R")
    title = "spreading law collapse"
    if hidden:
        title += f" ({hidden} point(s) with Delta <= Delta0 not shown)"
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def residuals_figure(res) -> Figure:
    """Residuals against We per series, and a normal Q-Q plot of the standardised residuals."""
    pts = res.points
    fig = Figure(figsize=(9.6, 4.0))
    ax1 = fig.add_subplot(121)
    ax2 = fig.add_subplot(122)
    for i, name in enumerate(res.series_names):
        p = pts[pts["series"] == name]
        ax1.plot(p["weber"], p["residual_mm"], MARKERS[i % len(MARKERS)], markersize=4, label=name)
    fl = pts[pts["flagged"].astype(bool)]
    if len(fl):
        ax1.plot(fl["weber"], fl["residual_mm"], "o", color="red", fillstyle="none", markersize=9, label="flagged")
    ax1.axhline(0, color="k", lw=0.8)
    if (pts["weber"] > 0).all():
        ax1.set_xscale("log")
    ax1.set_xlabel("We")
    ax1.set_ylabel("residual Delta - fit (mm)")
    ax1.set_title(f"residual RMS {res.residual_rms_mm:.3g} mm", fontsize=9)
    ax1.legend(fontsize=7)
    z = np.sort(pts["std_residual"].to_numpy(float))
    if z.size:
        q = stats.norm.ppf((np.arange(1, z.size + 1) - 0.5) / z.size)
        ax2.plot(q, z, "k.", markersize=4)
        lim = max(abs(q).max(), 1.0)
        ax2.plot([-lim, lim], [-lim, lim], "r-", lw=0.8)
    ax2.set_xlabel("normal quantile")
    ax2.set_ylabel("standardised residual")
    ax2.set_title("normal Q-Q", fontsize=9)
    fig.tight_layout()
    return fig
