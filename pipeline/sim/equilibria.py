"""Static equilibria of a free strip carrying a quasi-static drop, and their branches.

Unknowns: the segment angles ``theta`` (shape (N,)) of the strip, exactly
inextensible, left end at the origin.  Energy (units: B = gamma_hat = 1,
lengths in l_ec)::

    E(theta; Delta) = E_bend(theta) + lambda(X(theta); S1, S2, A)  [+ G * sum_i ds z_mid_i]

with the same discrete bending energy as :mod:`pipeline.sim.rod` (turning
angles, Voronoi length ds) and the capillary energy of
:mod:`pipeline.sim.drop` (interface length at fixed area A, contact points
at fractional arc lengths S1 = c - Delta/2, S2 = c + Delta/2).  The energy
is invariant under rigid motions; the left end is held at the origin and the
angle of the middle segment at zero, which removes the three rigid modes.
The Hessian of E in the remaining N - 1 angles (the constraint of fixed
area is built into lambda) decides stability: an equilibrium is *stable*
when it is positive definite.

Branches are followed in Delta by pseudo-arclength continuation (through
folds), started from the flat state at the low end, from energy minima
reached from wrapped shapes, and from given shapes (the end states of
dynamic runs).  See docs/equilibria.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from pipeline.errors import ParameterError, SimulationError
from pipeline.sim import drop as _drop


# ----------------------------------------------------------------------------- settings

@dataclass(frozen=True)
class BranchSettings:
    """Parameters of an equilibrium-branch computation (dimensionless, see module doc).

    Parameters
    ----------
    length : float
        Strip length L / l_ec.
    area : float
        Drop area A / l_ec^2 (> 0).
    spreading : tuple of float
        (LO, HI), range of the wet length Delta / l_ec, 0 < LO < HI <= L.
    segments : int
        Number of segments N of the discrete strip (same discretisation as
        the simulator).
    center : float or None
        Arc length of the middle of the wet zone; default L / 2.
    gravity : float
        G = mu g l_ec^3 / B (requires ``support``).
    support : bool
        Rigid support at z = 0 (a stiff penalty on the nodes below it).
    penalty : float
        Stiffness of the support penalty per unit length (units B / l_ec^4).
    step : float
        Initial continuation step (in the norm ||dtheta||_L2 + |dDelta|).
    max_points : int
        Upper bound on points per branch.
    """

    length: float = 4.6
    area: float = 1.5
    spreading: tuple[float, float] = (0.5, 4.6)
    segments: int = 60
    center: float | None = None
    gravity: float = 0.0
    support: bool = False
    penalty: float = 1e5
    step: float = 0.05
    max_points: int = 600

    def __post_init__(self):
        L = self.length
        if not (math.isfinite(L) and L > 0):
            raise ParameterError(f"length must be a positive number, got {L!r}")
        if not (math.isfinite(self.area) and self.area > 0):
            raise ParameterError(f"area must be a positive number, got {self.area!r}")
        lo, hi = self.spreading
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ParameterError(f"spreading range must be LO:HI with 0 < LO < HI, got {lo}:{hi}")
        if int(self.segments) != self.segments or self.segments < 8:
            raise ParameterError(f"segments must be an integer >= 8, got {self.segments!r}")
        c = L / 2 if self.center is None else self.center
        if hi / 2 > min(c, L - c) * (1 + 1e-12):
            raise ParameterError(f"spreading HI = {hi} does not fit on the strip: the wet zone centred at "
                                 f"{c:g} reaches past an end of a strip of length {L:g}")
        if self.gravity and not self.support:
            raise ParameterError("gravity without a support has no equilibrium for a free strip; "
                                 "add --support")
        if not (math.isfinite(self.gravity) and self.gravity >= 0):
            raise ParameterError(f"gravity must be >= 0, got {self.gravity!r}")
        if not self.penalty > 0:
            raise ParameterError(f"penalty must be > 0, got {self.penalty!r}")
        if not self.step > 0 or int(self.max_points) < 2:
            raise ParameterError("step must be > 0 and max_points >= 2")

    @property
    def ds(self) -> float:
        return self.length / self.segments

    @property
    def mid(self) -> float:
        return self.length / 2 if self.center is None else float(self.center)


# ----------------------------------------------------------------------------- the energy

class StripDropEnergy:
    """Energy of the strip + drop in reduced coordinates ``u``.

    Without support: ``u`` has shape (N-1,), ``theta = insert(u, m, 0)``
    with m = N // 2 (the gauge: rotation), the left end at the origin.
    With the support (z >= 0) and weight G: ``u = (z0, theta)`` of shape
    (N+1,): the left end at (0, z0) (horizontal translation removed; gravity
    and the support fix the rest), the support enforced by the penalty
    ``penalty/2 * ds * sum_k min(z_k, 0)^2`` on the nodes.
    """

    def __init__(self, settings: BranchSettings):
        self.s = settings
        self.n = settings.segments
        self.ds = settings.ds
        self.m = self.n // 2
        self.support = bool(settings.support)
        self.gravity = float(settings.gravity)
        self.penalty = float(settings.penalty)

    # coordinates
    def theta(self, u: np.ndarray) -> np.ndarray:
        if self.support:
            return u[1:]
        return np.insert(u, self.m, 0.0)

    def reduce(self, theta: np.ndarray, z0: float = 0.0) -> np.ndarray:
        if self.support:
            return np.concatenate(([z0], theta))
        return np.delete(theta - theta[self.m], self.m)

    def from_nodes(self, x: np.ndarray) -> np.ndarray:
        """Reduced coordinates of a node polyline x (shape (N+1, 2))."""
        x = np.asarray(x, float)
        return self.reduce(theta_of(x), float(x[0, 1]))

    def nodes(self, u: np.ndarray) -> np.ndarray:
        """Node positions X, shape (N+1, 2), from reduced coordinates u."""
        th = self.theta(u)
        x = np.zeros((self.n + 1, 2))
        x[1:, 0] = np.cumsum(self.ds * np.cos(th))
        x[1:, 1] = np.cumsum(self.ds * np.sin(th))
        if self.support:
            x[:, 1] += u[0]
        return x

    def wet(self, delta: float) -> tuple[float, float]:
        c, h, L = self.s.mid, 0.5 * delta, self.s.length
        return max(0.0, c - h), min(L, c + h)

    def _node_potential(self, x: np.ndarray) -> float:
        e = 0.0
        if self.gravity:
            z = x[:, 1]
            e += self.gravity * self.ds * float(np.sum(0.5 * (z[1:] + z[:-1])))
        if self.support:
            neg = np.minimum(x[:, 1], 0.0)
            e += 0.5 * self.penalty * self.ds * float(np.dot(neg, neg))
        return e

    def _node_potential_gradient(self, x: np.ndarray, G: np.ndarray) -> None:
        if self.gravity:
            w = np.full(self.n + 1, self.gravity * self.ds)
            w[0] *= 0.5
            w[-1] *= 0.5
            G[:, 1] += w
        if self.support:
            G[:, 1] += self.penalty * self.ds * np.minimum(x[:, 1], 0.0)

    # energy and gradient
    def energy(self, u: np.ndarray, delta: float) -> float:
        eb, ec = self.parts(u, delta)
        return eb + ec + self._node_potential(self.nodes(u))

    def parts(self, u: np.ndarray, delta: float) -> tuple[float, float]:
        """(bending, capillary) energies."""
        th = self.theta(u)
        d = np.diff(th)
        s1, s2 = self.wet(delta)
        return 0.5 * float(np.dot(d, d)) / self.ds, _drop.capillary_energy(self.nodes(u), s1, s2, self.s.area,
                                                                            ds=self.ds)

    def gradient(self, u: np.ndarray, delta: float) -> np.ndarray:
        """dE/du, shape of u."""
        th = self.theta(u)
        d = np.diff(th) / self.ds
        g = np.zeros(self.n)
        g[1:] += d
        g[:-1] -= d
        s1, s2 = self.wet(delta)
        x = self.nodes(u)
        G = _drop.capillary_gradient(x, s1, s2, self.s.area, ds=self.ds)
        self._node_potential_gradient(x, G)
        # X_k depends on theta_i for k > i: dX_k/dtheta_i = ds (-sin, cos)
        suffix = np.cumsum(G[::-1], axis=0)[::-1]            # sum_{k >= j} G_k
        tail = suffix[1:]                                   # sum_{k > i} G_k, i = 0..N-1
        g += self.ds * (-np.sin(th) * tail[:, 0] + np.cos(th) * tail[:, 1])
        if self.support:
            return np.concatenate(([suffix[0, 1]], g))
        return np.delete(g, self.m)

    def hessian(self, u: np.ndarray, delta: float, h: float = 1e-6) -> np.ndarray:
        """Symmetrised central-difference Hessian of the energy, shape (N-1, N-1)."""
        k = u.size
        H = np.empty((k, k))
        for i in range(k):
            e = np.zeros(k)
            e[i] = h
            H[:, i] = (self.gradient(u + e, delta) - self.gradient(u - e, delta)) / (2 * h)
        return 0.5 * (H + H.T)

    def d_delta(self, u: np.ndarray, delta: float, h: float = 1e-6) -> np.ndarray:
        """d(gradient)/d(Delta), shape (N-1,) (central differences; one-sided at Delta = L)."""
        top = 2 * min(self.s.mid, self.s.length - self.s.mid)
        if delta + h > top:
            return (self.gradient(u, delta) - self.gradient(u, delta - h)) / h
        return (self.gradient(u, delta + h) - self.gradient(u, delta - h)) / (2 * h)


# ----------------------------------------------------------------------------- measures

def encapsulation(x: np.ndarray, s1: float, s2: float, area: float, ds: float) -> float:
    """The simulator's encapsulation measure (:func:`pipeline.sim.simulate.encapsulation`).

    Parameters
    ----------
    x : ndarray, shape (N+1, 2)
        Strip nodes.
    s1, s2 : float
        Contact-point arc lengths.
    area : float
        Drop area.
    ds : float
        Segment length.
    """
    from pipeline.sim.simulate import encapsulation as _enc
    return float(_enc(x, s1, s2, area, ds))


@njit(cache=True)
def _crosses(x: np.ndarray) -> bool:
    """Whether two non-adjacent segments of polyline x (shape (N+1, 2)) properly intersect."""
    n = x.shape[0] - 1
    for i in range(n):
        ax, az, bx, bz = x[i, 0], x[i, 1], x[i + 1, 0], x[i + 1, 1]
        lox, hix = min(ax, bx), max(ax, bx)
        loz, hiz = min(az, bz), max(az, bz)
        for j in range(i + 2, n):
            cx, cz, dx, dz = x[j, 0], x[j, 1], x[j + 1, 0], x[j + 1, 1]
            if max(cx, dx) < lox or min(cx, dx) > hix or max(cz, dz) < loz or min(cz, dz) > hiz:
                continue
            o1 = (bx - ax) * (cz - az) - (bz - az) * (cx - ax)
            o2 = (bx - ax) * (dz - az) - (bz - az) * (dx - ax)
            o3 = (dx - cx) * (az - cz) - (dz - cz) * (ax - cx)
            o4 = (dx - cx) * (bz - cz) - (dz - cz) * (bx - cx)
            if o1 * o2 < 0.0 and o3 * o4 < 0.0:
                return True
    return False


def self_crossing(x: np.ndarray) -> bool:
    """Whether the polyline x (shape (N+1, 2)) crosses itself (non-adjacent segments intersect)."""
    return bool(_crosses(np.ascontiguousarray(x, dtype=float)))


def shape_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Largest node distance between two shapes after the best rigid motion (no reflection).

    Parameters
    ----------
    x, y : ndarray, shape (N+1, 2)
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.shape != y.shape:
        raise ParameterError(f"shapes differ: {x.shape} vs {y.shape}")
    xc, yc = x - x.mean(0), y - y.mean(0)
    u, _, vt = np.linalg.svd(xc.T @ yc)
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1.0, d]) @ vt
    return float(np.max(np.hypot(*(xc @ r - yc).T)))


# ----------------------------------------------------------------------------- solvers

@dataclass
class Point:
    """One equilibrium: reduced angles, spreading, measures."""

    u: np.ndarray
    delta: float
    energy: float
    stable: bool
    min_eig: float
    encapsulation: float
    crossing: bool
    x: np.ndarray = field(repr=False, default=None)


def _point(model: StripDropEnergy, u: np.ndarray, delta: float, H: np.ndarray | None = None) -> Point:
    if H is None:
        H = model.hessian(u, delta)
    ev = float(np.linalg.eigvalsh(H)[0])
    x = model.nodes(u)
    s1, s2 = model.wet(delta)
    return Point(u=u.copy(), delta=float(delta), energy=model.energy(u, delta), stable=ev > 0, min_eig=ev,
                 encapsulation=encapsulation(x, s1, s2, model.s.area, model.ds), crossing=self_crossing(x), x=x)


def newton(model: StripDropEnergy, u: np.ndarray, delta: float, tol: float = 1e-10, max_iter: int = 40,
           minimize: bool = False) -> tuple[np.ndarray, bool]:
    """Equilibrium at fixed Delta by Newton's method (``minimize``: modified Newton with line search).

    Returns the reduced angles and whether the gradient fell below ``tol``.
    """
    u = u.copy()
    for _ in range(max_iter):
        g = model.gradient(u, delta)
        if float(np.max(np.abs(g))) < tol:
            return u, True
        H = model.hessian(u, delta)
        if minimize:
            w, v = np.linalg.eigh(H)
            w = np.maximum(np.abs(w), 1e-3 * max(1.0, np.max(np.abs(w))) * 1e-3)
            du = -(v @ ((v.T @ g) / w))
            e0 = model.energy(u, delta)
            t = 1.0
            while t > 1e-6:
                try:
                    if model.energy(u + t * du, delta) < e0 + 1e-4 * t * float(g @ du):
                        break
                except Exception:
                    pass
                t *= 0.5
            step = t * du
        else:
            step = np.linalg.solve(H, -g)
        mx = float(np.max(np.abs(step)))
        if mx > 0.5:
            step *= 0.5 / mx
        u = u + step
        if not np.all(np.isfinite(u)):
            return u, False
    return u, float(np.max(np.abs(model.gradient(u, delta)))) < tol


def continue_branch(model: StripDropEnergy, u0: np.ndarray, delta0: float, direction: float = 1.0,
                    progress_cb=None) -> list[Point]:
    """Follow the branch through (u0, delta0) by pseudo-arclength continuation.

    ``direction`` (+1 / -1) picks the initial sense in Delta.  Stops when
    Delta leaves the range, after ``max_points``, or when the step collapses.
    """
    s = model.s
    lo, hi = s.spreading
    wts = np.full(u0.size + 1, model.ds)          # L2 norm of the angle field ...
    wts[-1] = 1.0                                 # ... plus |dDelta|
    y = np.append(u0, delta0)
    H = model.hessian(u0, delta0)
    pts = [_point(model, u0, delta0, H)]
    # initial tangent: H z = -F_delta
    fd = model.d_delta(u0, delta0)
    try:
        z = np.linalg.solve(H, -fd)
        tau = np.append(z, 1.0)
    except np.linalg.LinAlgError:
        tau = np.zeros_like(y)
        tau[-1] = 1.0
    tau *= direction / math.sqrt(float(tau @ (wts * tau)))
    h = s.step
    hmin, hmax = 1e-5, 2 * s.step
    fails = 0
    while len(pts) < s.max_points:
        yp = y + h * tau
        if yp[-1] > s.length:
            yp[-1] = s.length
        yc, ok, J = yp.copy(), False, None
        for it in range(30 if model.support else 10):
            uu, dd = yc[:-1], min(yc[-1], s.length)
            try:
                F = model.gradient(uu, dd)
                Hc = model.hessian(uu, dd)
                Fd = model.d_delta(uu, dd)
            except Exception:
                break
            r = np.append(F, float(tau @ (wts * (yc - yp))))
            J = np.zeros((yc.size, yc.size))
            J[:-1, :-1] = Hc
            J[:-1, -1] = Fd
            J[-1] = tau * wts
            try:
                dy = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                break
            yc = yc + dy
            if float(np.max(np.abs(dy))) < 1e-10 and float(np.max(np.abs(F))) < 1e-8:
                ok = True
                break
        if not ok:
            h *= 0.5
            fails += 1
            if h < hmin:
                break
            continue
        if yc[-1] < lo - 1e-12 or yc[-1] > hi + 1e-12:
            # left the requested range: land on its end by a Newton solve at fixed Delta
            edge = lo if yc[-1] < lo else hi
            if abs(edge - y[-1]) < 1e-9:
                break
            w = (edge - y[-1]) / (yc[-1] - y[-1])
            guess = y[:-1] + w * (yc[:-1] - y[:-1])
            ue, ok = newton(model, guess, edge)
            # keep the landing only if it stayed on this branch (close to the interpolated shape)
            if ok and math.sqrt(float(np.sum((ue - guess) ** 2)) * model.ds) < 0.5 * h:
                pts.append(_point(model, ue, edge))
                break
            h *= 0.5                                # approach the end of the range in smaller steps
            if h < hmin:
                break
            continue
        # new tangent from the bordered system
        J[-1] = tau * wts
        rhs = np.zeros(yc.size)
        rhs[-1] = 1.0
        tn = np.linalg.solve(J, rhs)
        tn /= math.sqrt(float(tn @ (wts * tn)))
        if float(tn @ (wts * tau)) < 0:
            tn = -tn
        y, tau = yc, tn
        p = _point(model, y[:-1], y[-1], J[:-1, :-1] if it > 0 else None)
        pts.append(p)
        if progress_cb is not None:
            progress_cb(p)
        if p.crossing:
            break                                   # the strip crosses itself: no physical branch beyond
        h = min(hmax, h * (1.5 if it <= 3 else 1.0))
    return pts


def wrapped_guess(model: StripDropEnergy, delta: float, turn: float) -> np.ndarray:
    """Reduced angles of a strip whose wet zone is a circular arc of total turning ``turn`` (radians)."""
    s = (np.arange(model.n) + 0.5) * model.ds
    s1, s2 = model.wet(delta)
    k = turn / max(delta, model.ds)
    # the drop sits on the upper side: the strip curls upward around it (counter-clockwise)
    th = k * (np.clip(s, s1, s2) - model.s.mid)
    u = model.reduce(th)
    if model.support:                               # rest the lowest node on the support
        u[0] = -float(np.min(model.nodes(u)[:, 1]))
    return u


def on_branch(branches: list[list[Point]], p: Point, tol: float, ds: float) -> bool:
    """Whether point p lies on one of the computed branches.

    Same Delta (linear interpolation between consecutive points) and L2
    distance of the angle fields ``sqrt(sum(du^2) ds) < tol``.
    """
    for br in branches:
        d = np.array([q.delta for q in br])
        for q in br:                                # near a computed point (ends of a branch included)
            if math.sqrt(float(np.sum((q.u - p.u) ** 2)) * ds + (q.delta - p.delta) ** 2) < tol:
                return True
        for k in range(len(br) - 1):
            a, b = d[k], d[k + 1]
            if min(a, b) - 1e-9 <= p.delta <= max(a, b) + 1e-9:
                w = 0.0 if b == a else (p.delta - a) / (b - a)
                u = (1 - w) * br[k].u + w * br[k + 1].u
                if math.sqrt(float(np.sum((u - p.u) ** 2)) * ds) < tol:
                    return True
    return False


def theta_of(x: np.ndarray) -> np.ndarray:
    """Segment angles (unwrapped) of a polyline, shape (N,)."""
    e = np.diff(np.asarray(x, float), axis=0)
    return np.unwrap(np.arctan2(e[:, 1], e[:, 0]))


def compute_branches(settings: BranchSettings, seeds: list[tuple[float, np.ndarray]] = (),
                     turns=(1.2 * math.pi, 1.6 * math.pi), log=None) -> list[list[Point]]:
    """All branches found from the flat state, from wrapped shapes, and from ``seeds``.

    Parameters
    ----------
    settings : BranchSettings
    seeds : list of (Delta, x) with x of shape (N+1, 2)
        Extra starting shapes (e.g. the end states of dynamic runs).
    turns : sequence of float
        Total turning angles of the wrapped starting shapes.

    Returns
    -------
    list of list of Point
        Each branch ordered along its arclength.
    """
    model = StripDropEnergy(settings)
    lo, hi = settings.spreading
    hi = min(hi, settings.length)
    branches: list[list[Point]] = []
    tol = max(0.05, 1.5 * settings.step)            # about the spacing of the points on a branch

    def add_from(u, delta, label):
        u, ok = newton(model, u, delta, minimize=True, max_iter=80)
        if not ok:
            u, ok = newton(model, u, delta)
        if not ok:
            if log:
                log(f"equilibria: no equilibrium reached from {label} at Delta = {delta:g}")
            return
        p = _point(model, u, delta)
        if on_branch(branches, p, tol, model.ds):
            if log:
                log(f"equilibria: {label} at Delta = {delta:g} lies on a known branch")
            return
        fwd = continue_branch(model, u, delta, +1.0)
        bwd = continue_branch(model, u, delta, -1.0)
        br = bwd[::-1] + fwd[1:]
        # keep only the parts that no earlier branch already covers (a start may retrace a known branch)
        new = [not on_branch(branches, q, tol, model.ds) for q in br]
        pieces, cur = [], []
        for q, fresh in zip(br, new):
            if fresh:
                cur.append(q)
            else:
                if len(cur) >= 2:
                    pieces.append(cur)
                cur = []
        if len(cur) >= 2:
            pieces.append(cur)
        if not pieces and log:
            log(f"equilibria: the branch from {label} at Delta = {delta:g} retraces known branches")
        for piece in pieces:
            branches.append(piece)
            if log:
                log(f"equilibria: branch {len(branches) - 1} from {label} at Delta = {delta:g}: {len(piece)} points, "
                    f"Delta in [{min(q.delta for q in piece):.3f}, {max(q.delta for q in piece):.3f}]")

    add_from(model.reduce(np.zeros(model.n)), lo, "the flat state")
    for d, x in seeds:
        if lo <= d <= hi:
            add_from(model.from_nodes(x), d, "a given shape")
    for d in (hi, 0.5 * (lo + hi)):
        for t in turns:
            add_from(wrapped_guess(model, d, t), d, f"a wrapped shape (turn {t / math.pi:.2f} pi)")
    if not branches:
        raise SimulationError("equilibria: no equilibrium found in the spreading range "
                              f"{lo:g}:{hi:g} (length {settings.length:g}, area {settings.area:g})")
    return branches


def branches_table(branches: list[list[Point]]):
    """DataFrame with columns branch, spreading, encapsulation, energy, stable, min_eigenvalue, self_crossing."""
    import pandas as pd
    rows = []
    for b, br in enumerate(branches):
        for p in br:
            rows.append(dict(branch=b, spreading=p.delta, encapsulation=p.encapsulation, energy=p.energy,
                             stable=bool(p.stable), min_eigenvalue=p.min_eig, self_crossing=bool(p.crossing)))
    return pd.DataFrame(rows)


def bistable_range(branches: list[list[Point]]) -> list[tuple[float, float]]:
    """Delta intervals where at least two distinct stable equilibria coexist (on a grid of the range)."""
    allp = [p for br in branches for p in br]
    if not allp:
        return []
    lo, hi = min(p.delta for p in allp), max(p.delta for p in allp)
    grid = np.linspace(lo, hi, 400)
    counts = np.zeros(grid.size, int)
    for br in branches:
        d = np.array([p.delta for p in br])
        st = np.array([p.stable and not p.crossing for p in br])
        for k in range(len(br) - 1):
            if st[k] and st[k + 1]:
                a, b = sorted((d[k], d[k + 1]))
                counts[(grid >= a) & (grid <= b)] += 1
    out, start = [], None
    for g, c in zip(grid, counts >= 2):
        if c and start is None:
            start = g
        if not c and start is not None:
            out.append((float(start), float(g)))
            start = None
    if start is not None:
        out.append((float(start), float(grid[-1])))
    return out


def plot_branches(branches: list[list[Point]], path, settings: BranchSettings) -> None:
    """Figure in the style of the seed's figure 6: x Delta/l_ec, y encapsulation; stable solid, unstable dashed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for b, br in enumerate(branches):
        d = np.array([p.delta for p in br])
        e = np.array([p.encapsulation for p in br])
        st = np.array([p.stable for p in br])
        col = colors[b % len(colors)]
        k0 = 0
        for k in range(1, len(br) + 1):
            if k == len(br) or st[k] != st[k0]:
                seg = slice(k0, min(k + 1, len(br)))
                ax.plot(d[seg], e[seg], "-" if st[k0] else "--", color=col, lw=1.8 if st[k0] else 1.2,
                        label=f"branch {b}" if k0 == 0 else None)
                k0 = k
    for a, b in bistable_range(branches):
        ax.axvspan(a, b, color="0.9", zorder=0, label="bistable" if a == bistable_range(branches)[0][0] else None)
    ax.plot([], [], "k-", lw=1.8, label="stable")
    ax.plot([], [], "k--", lw=1.2, label="unstable")
    ax.set_xlabel(r"$\Delta / \ell_{ec}$")
    ax.set_ylabel("encapsulation")
    ax.set_title(f"equilibria, A = {settings.area:g} l_ec^2, L = {settings.length:g} l_ec "
                 "(solid stable, dashed unstable)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


# ----------------------------------------------------------------------------- command line

def _parse_range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in str(text).split(":"))
    except ValueError:
        raise ParameterError(f"--spreading must be LO:HI (two numbers), got {text!r}") from None
    return lo, hi


#: dynamic runs whose end states seed the branches: (Delta, drag, duration); flat start at rest.
#: The figure-5 runs (drag 1.04) run to rest; the low-drag run reaches the wrapped state.
DYNAMIC_SEEDS = ((2.5, 1.04, 30.0), (4.0, 1.04, 30.0), (4.0, 0.3, 60.0))


def dynamic_seeds(settings: BranchSettings, runs=DYNAMIC_SEEDS):
    """End states of dynamic runs of :func:`pipeline.sim.simulate.simulate`, as a list of (Delta, x).

    ``x`` has shape (N+1, 2); the runs use the settings' length, area,
    segments, drop centre, gravity and support; flat start at rest.
    """
    from pipeline.sim.scene import Scene
    from pipeline.sim.simulate import simulate
    out = []
    for d, drag, duration in runs:
        if not settings.spreading[0] <= d <= settings.spreading[1]:
            continue
        scene = Scene.from_dict({"strip": {"length": settings.length, "segments": settings.segments},
                                 "drop": {"area": settings.area, "spreading": d, "center": settings.mid},
                                 "forces": {"drag": drag, "gravity": settings.gravity,
                                            "support": settings.support},
                                 "run": {"duration": duration}},
                                name=f"seed Delta={d:g} drag={drag:g}")
        res = simulate(scene)
        out.append((d, np.asarray(res.x[-1])))
    return out


def cli_main(args) -> int:
    """``pipeline equilibria --length L --area A --spreading LO:HI --out DIR [--gravity G] [--support] [--segments N]``."""
    import pandas as pd  # noqa: F401
    from pipeline.outputs import atomic_output_dir, write_json
    from pipeline.progress import progress

    lo, hi = _parse_range(args.spreading)
    settings = BranchSettings(length=float(args.length), area=float(args.area), spreading=(lo, hi),
                              segments=int(getattr(args, "segments", None) or 60),
                              gravity=float(getattr(args, "gravity", 0.0) or 0.0),
                              support=bool(getattr(args, "support", False)))
    seeds = []
    notes = []
    if not getattr(args, "no_dynamic", False):
        try:
            seeds = dynamic_seeds(settings)
        except ImportError as exc:
            notes.append(f"no dynamic seeds: {exc}")
    import sys
    bar = progress(total=None, desc="equilibria", unit="branch")
    branches = compute_branches(settings, seeds=seeds, log=lambda m: (bar.update(1), print(m, file=sys.stderr)))
    bar.close()
    df = branches_table(branches)
    with atomic_output_dir(args.out) as d:
        df.to_csv(d / "branches.csv", index=False)
        plot_branches(branches, d / "branches.png", settings)
        write_json(d / "branches.json", {
            "length": settings.length, "area": settings.area, "spreading": [lo, hi],
            "segments": settings.segments, "n_branches": len(branches),
            "bistable_ranges": bistable_range(branches), "notes": notes,
            "encapsulation_definition": "pipeline.geometry.encapsulation_of, as the simulator and tracker (README, docs/sim.md)"})
    for a, b in bistable_range(branches):
        print(f"bistable for Delta in [{a:.3f}, {b:.3f}]")
    print(f"{len(branches)} branch(es), {len(df)} points -> {args.out}")
    return 0
