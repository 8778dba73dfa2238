"""The falling drop's trajectory: a ballistic fit, the impact instant and speed.

Image rows grow downwards, so a drop falling under gravity g follows
``y(t) = y0 + v0 t + g t^2 / 2`` (px, frames) and ``x(t) = x0 + u t``.  With g
known (metadata, converted to px/frame^2) the fit is linear in (y0, v0);
g can also be left free and is then reported.  The impact instant is when
the disc's lowest point ``y(t) + R`` reaches the strip's upper face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Ballistic:
    """Fitted trajectory (px, frames).

    Attributes
    ----------
    y0, v0, g : float
        Row at frame 0, row speed (px/frame, positive down), acceleration (px/frame^2).
    x0, u : float
        Column at frame 0 and column speed.
    rms : float
        RMS residual of the rows, px.
    n : int
        Frames used.
    """

    y0: float
    v0: float
    g: float
    x0: float
    u: float
    rms: float
    n: int

    def y(self, t):
        return self.y0 + self.v0 * t + 0.5 * self.g * np.asarray(t) ** 2

    def x(self, t):
        return self.x0 + self.u * np.asarray(t)

    def vy(self, t):
        return self.v0 + self.g * np.asarray(t)


def fit_ballistic(t: np.ndarray, x: np.ndarray, y: np.ndarray, g: float | None) -> Ballistic:
    """Least-squares ballistic fit of drop centres.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Frame indices (fractional allowed).
    x, y : ndarray, shape (n,)
        Centre column and row, px.
    g : float or None
        Gravity in px/frame^2 (positive: down the image); None: fitted
        (needs n >= 4).
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    tm = t.mean()
    tt = t - tm
    if g is None:
        a = np.column_stack([np.ones_like(tt), tt, 0.5 * tt ** 2])
        sol, *_ = np.linalg.lstsq(a, y, rcond=None)
        c0, c1, gg = sol
    else:
        gg = g
        a = np.column_stack([np.ones_like(tt), tt])
        sol, *_ = np.linalg.lstsq(a, y - 0.5 * gg * tt ** 2, rcond=None)
        c0, c1 = sol
    # back to t = 0
    v0 = c1 - gg * tm
    y0 = c0 - c1 * tm + 0.5 * gg * tm ** 2
    px = np.polyfit(tt, x, 1) if t.size >= 2 else (0.0, x.mean())
    u, xm = px
    fit = Ballistic(y0=float(y0), v0=float(v0), g=float(gg), x0=float(xm - u * tm), u=float(u), rms=0.0, n=t.size)
    fit.rms = float(np.sqrt(np.mean((fit.y(t) - y) ** 2)))
    return fit


def impact_instant(fit: Ballistic, radius: float, face_row, t_lo: float, t_hi: float) -> float | None:
    """Frame (fractional) at which ``y(t) + radius`` reaches the face.

    Parameters
    ----------
    fit : Ballistic
    radius : float
        Drop radius, px.
    face_row : callable
        Row of the strip's upper face at a column, px.
    t_lo, t_hi : float
        Bracket to search (frames).

    Returns
    -------
    float or None when the drop never reaches the face within the bracket.
    """
    def gap(t):
        return face_row(float(fit.x(t))) - (float(fit.y(t)) + radius)

    a, b = t_lo, t_hi
    ga, gb = gap(a), gap(b)
    if ga < 0:
        return None
    if gb > 0:
        # extend the bracket a little (the drop meets the strip between frames)
        for _ in range(40):
            b += max(1.0, 0.25 * (b - a))
            gb = gap(b)
            if gb <= 0:
                break
        else:
            return None
    for _ in range(80):
        mid = 0.5 * (a + b)
        if gap(mid) > 0:
            a = mid
        else:
            b = mid
    return 0.5 * (a + b)
