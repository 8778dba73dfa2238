"""Static planar elastica in angle coordinates (no time stepping).

The strip is cut into ``N`` segments of length ``ds = L / N``; the unknowns
are the tangent angles ``theta_i`` of the segments (exactly inextensible).
Node ``k`` sits at ``x_k = x_0 + ds * sum_{i<k} (cos theta_i, sin theta_i)``.

Discrete energy (stiffness ``B``)::

    E_b = B/2 * sum_{j=1}^{N-1} (theta_j - theta_{j-1})^2 / ds
        + B/2 * (theta_0 - alpha_left)^2 / (ds/2)          # left clamp
        + B/2 * (theta_{N-1} - alpha_right)^2 / (ds/2)     # right clamp
    V   = - sum_points F . x                              # dead loads

Distributed weight ``q`` (force per length, along -z) acts at segment
midpoints (midpoint rule), a dead tip force ``P`` at node ``N``.  A pinned
or clamped right end is held at a prescribed position by a reaction force
(a Lagrange multiplier).  The Hessian in ``theta`` is tridiagonal (dead
loads only add to its diagonal), so each Newton step costs ``O(N)``; a held
right end adds a 2x2 Schur complement.  Large loads are reached by
continuation in a load factor.  The scheme is second order in ``ds``
(:func:`richardson` removes the leading error).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_banded
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from pipeline.errors import ParameterError, SimulationError

LEFT_ENDS = ("clamped", "pinned")
RIGHT_ENDS = ("free", "pinned", "clamped")


@dataclass(frozen=True)
class StaticProblem:
    """A static elastica problem.

    Parameters
    ----------
    length : float
        Strip length L (length unit of the problem).
    segments : int
        Number of segments N (>= 2; >= 3 with two clamped ends).
    stiffness : float
        Bending stiffness B (force x length^2).
    left : {"clamped", "pinned"}
        Left end (S = 0), held at the origin; clamped means tangent at
        angle ``left_angle`` (radians, from +x).
    right : {"free", "pinned", "clamped"}
        Right end (S = L); pinned/clamped ends are held at
        ``right_position`` (default ``(L, 0)``), clamped with tangent angle
        ``right_angle``.
    weight : float
        Distributed weight q (force per length, pointing along -z).
    tip_force : tuple of float
        Dead force ``(Px, Pz)`` at the free right end (force units).
    """

    length: float = 1.0
    segments: int = 200
    stiffness: float = 1.0
    left: str = "clamped"
    right: str = "free"
    left_angle: float = 0.0
    right_angle: float = 0.0
    right_position: tuple[float, float] | None = None
    weight: float = 0.0
    tip_force: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        if not (np.isfinite(self.length) and self.length > 0):
            raise ParameterError(f"length must be a positive number, got {self.length!r}")
        if not (np.isfinite(self.stiffness) and self.stiffness > 0):
            raise ParameterError(f"stiffness must be a positive number, got {self.stiffness!r}")
        if self.left not in LEFT_ENDS:
            raise ParameterError(f"left end must be one of {LEFT_ENDS}, got {self.left!r}")
        if self.right not in RIGHT_ENDS:
            raise ParameterError(f"right end must be one of {RIGHT_ENDS}, got {self.right!r}")
        nmin = 3 if (self.left == "clamped" and self.right == "clamped") else 2
        if int(self.segments) != self.segments or self.segments < nmin:
            raise ParameterError(f"segments must be an integer >= {nmin}, got {self.segments!r}")
        if not np.isfinite(self.weight):
            raise ParameterError(f"weight must be finite, got {self.weight!r}")
        if len(self.tip_force) != 2 or not np.all(np.isfinite(self.tip_force)):
            raise ParameterError(f"tip_force must be two finite numbers (Px, Pz), got {self.tip_force!r}")
        if self.right != "free" and any(self.tip_force):
            raise ParameterError("tip_force applies to a free right end only; "
                                 f"the right end is {self.right!r}")
        if self.right_position is not None:
            if self.right == "free":
                raise ParameterError("right_position is only used with a pinned or clamped right end")
            d = float(np.hypot(*self.right_position))
            if not d < self.length:
                if not (d == self.length and self.right_position[1] == 0):
                    raise ParameterError(f"right_position {self.right_position} is {d:.6g} from the left end, "
                                         f"out of reach of a strip of length {self.length}")

    @property
    def ds(self) -> float:
        return self.length / self.segments

    def held_position(self) -> np.ndarray | None:
        if self.right == "free":
            return None
        if self.right_position is None:
            return np.array([self.length, 0.0])
        return np.asarray(self.right_position, dtype=float)


@dataclass
class StaticResult:
    """Equilibrium of a :class:`StaticProblem`.

    Attributes
    ----------
    theta : ndarray, shape (N,)
        Segment angles (radians).
    x : ndarray, shape (N+1, 2)
        Node positions (x, z).
    s : ndarray, shape (N+1,)
        Arc length of the nodes.
    energy : float
        Total potential energy (bending + loads).
    reaction : ndarray, shape (2,) or None
        Force applied on the strip by a held right end.
    iterations : int
        Newton iterations, all load steps together.
    load_steps : int
        Accepted continuation steps.
    residual : float
        Final max |dE/dtheta_i| / ds (moment balance per length).
    stable : bool
        Whether the Hessian (on the constraint's tangent space) is positive definite.
    """

    theta: np.ndarray
    x: np.ndarray
    s: np.ndarray
    energy: float
    reaction: np.ndarray | None
    iterations: int
    load_steps: int
    residual: float
    stable: bool
    problem: StaticProblem = field(repr=False, default=None)

    @property
    def tip(self) -> np.ndarray:
        """Position of the right end, shape (2,)."""
        return self.x[-1]

    @property
    def tip_angle(self) -> float:
        """Tangent angle at S = L, quadratic extrapolation of the last three segments."""
        t = self.theta
        return float((15 * t[-1] - 10 * t[-2] + 3 * t[-3]) / 8)


# ----------------------------------------------------------------------------- kernels

def _positions(theta: np.ndarray, ds: float) -> np.ndarray:
    x = np.zeros((theta.size + 1, 2))
    x[1:, 0] = np.cumsum(ds * np.cos(theta))
    x[1:, 1] = np.cumsum(ds * np.sin(theta))
    return x


def _carried_force(p: StaticProblem, lam: float) -> np.ndarray:
    """Applied force carried by each segment (beyond it + half its own), shape (N, 2)."""
    n = p.segments
    ds = p.ds
    r = np.zeros((n, 2))
    if p.weight:
        r[:, 1] -= lam * p.weight * ds * (n - 1 - np.arange(n) + 0.5)
    if any(p.tip_force):
        r += lam * np.asarray(p.tip_force, dtype=float)
    return r


def _bending(p: StaticProblem, theta: np.ndarray, lam: float):
    """Bending energy, gradient (N,), and tridiagonal Hessian in banded form (3, N)."""
    ds, b = p.ds, p.stiffness
    n = theta.size
    d = np.diff(theta)
    e = 0.5 * b * np.dot(d, d) / ds
    g = np.zeros(n)
    g[1:] += b * d / ds
    g[:-1] -= b * d / ds
    ab = np.zeros((3, n))
    diag = np.zeros(n)
    diag[1:] += b / ds
    diag[:-1] += b / ds
    ab[0, 1:] = -b / ds
    ab[2, :-1] = -b / ds
    if p.left == "clamped":
        a = lam * p.left_angle
        e += b * (theta[0] - a) ** 2 / ds
        g[0] += 2 * b * (theta[0] - a) / ds
        diag[0] += 2 * b / ds
    if p.right == "clamped":
        a = lam * p.right_angle
        e += b * (theta[-1] - a) ** 2 / ds
        g[-1] += 2 * b * (theta[-1] - a) / ds
        diag[-1] += 2 * b / ds
    ab[1] = diag
    return e, g, ab


def _system(p: StaticProblem, theta: np.ndarray, f: np.ndarray, lam: float, target: np.ndarray | None):
    """Gradient of the Lagrangian, banded Hessian, constraint Jacobian (2, N), constraint value (2,)."""
    ds = p.ds
    e, g, ab = _bending(p, theta, lam)
    c, s = np.cos(theta), np.sin(theta)
    r = _carried_force(p, lam) + f[None, :]
    # dV/dtheta_i = -ds n_i . R_i, n_i = (-sin, cos); d2 = ds t_i . R_i on the diagonal
    g = g - ds * (-s * r[:, 0] + c * r[:, 1])
    ab = ab.copy()
    ab[1] += ds * (c * r[:, 0] + s * r[:, 1])
    if target is None:
        return g, ab, None, None
    jac = ds * np.vstack((-s, c))           # d x_N / d theta, shape (2, N)
    cval = np.array([ds * c.sum(), ds * s.sum()]) - target
    return g, ab, jac, cval


def _energy(p: StaticProblem, theta: np.ndarray, lam: float = 1.0) -> float:
    e, _, _ = _bending(p, theta, lam)
    x = _positions(theta, p.ds)
    if p.weight:
        zmid = 0.5 * (x[1:, 1] + x[:-1, 1])
        e += lam * p.weight * p.ds * zmid.sum()
    if any(p.tip_force):
        e -= lam * float(np.dot(p.tip_force, x[-1]))
    return float(e)


def _negative_pivots(diag: np.ndarray, off: np.ndarray) -> int:
    """Number of negative eigenvalues of a symmetric tridiagonal matrix (Sylvester, LDL^T pivots)."""
    tiny = np.finfo(float).tiny
    d = diag[0]
    count = int(d < 0)
    for i in range(1, diag.size):
        d = diag[i] - off[i - 1] ** 2 / (d if d != 0 else tiny)
        count += d < 0
    return count


def _hessian_stable(ab: np.ndarray, jac: np.ndarray | None) -> bool:
    """Positive definiteness of the Hessian on the constraint's tangent space (O(N)).

    With a held end (constraint Jacobian D, 2 x N), Haynsworth's inertia
    additivity gives neg(Z^T H Z) = neg(H) + pos(D H^-1 D^T) - 2.
    """
    diag, off = ab[1], ab[0, 1:]
    if jac is None:
        return _negative_pivots(diag, off) == 0
    diag = diag * (1 + 1e-13) + 1e-13 * np.max(np.abs(diag))   # step off an exactly singular H
    abs_ = ab.copy()
    abs_[1] = diag
    w = solve_banded((1, 1), abs_, jac.T)
    schur = jac @ w
    ev = np.linalg.eigvalsh(0.5 * (schur + schur.T))
    return _negative_pivots(diag, off) + int(np.sum(ev > 0)) - 2 == 0


def _kkt_solve(ab: np.ndarray, jac: np.ndarray, g: np.ndarray, cval: np.ndarray):
    """Solve [[H, -D^T], [D, 0]] [dth, df] = [-g, -c] by sparse LU (O(N); H may be singular alone)."""
    n = g.size
    h = sp.diags([ab[0, 1:], ab[1], ab[2, :-1]], [1, 0, -1], shape=(n, n))
    dt = sp.csr_matrix(jac)
    k = sp.bmat([[h, -dt.T], [dt, None]], format="csc")
    sol = spla.splu(k).solve(np.concatenate((-g, -cval)))
    return sol[:n], sol[n:]


def _newton(p, theta, f, lam, target, tol, max_iter):
    """Newton iterations at fixed load factor; returns (theta, f, iters, residual, ok)."""
    ds = p.ds
    scale = p.stiffness / p.length ** 2 + abs(p.weight) + np.hypot(*p.tip_force) / p.length
    # round-off floor of the discrete moment balance: eps * B / ds^2 (per length)
    tol_abs = max(tol * scale, 1e3 * np.finfo(float).eps * p.stiffness / ds ** 2)
    for it in range(1, max_iter + 1):
        g, ab, jac, cval = _system(p, theta, f, lam, target)
        if target is None:
            dth = solve_banded((1, 1), ab, -g)
            df = np.zeros(2)
        else:
            dth, df = _kkt_solve(ab, jac, g, cval)
        if not np.all(np.isfinite(dth)):
            return theta, f, it, np.inf, False
        step = float(np.max(np.abs(dth)))
        if step > 1.0:                           # damp wild steps (continuation will retry)
            dth *= 1.0 / step
            df *= 1.0 / step
        theta = theta + dth
        f = f + df
        if step < 1e-13:
            break
        res = float(np.max(np.abs(g))) / ds
        if res < tol_abs and step < 1e-9:
            break
    g, ab, jac, cval = _system(p, theta, f, lam, target)
    res = float(np.max(np.abs(g))) / ds
    cerr = 0.0 if cval is None else float(np.max(np.abs(cval)))
    ok = res < 10 * tol_abs and cerr < 1e-10 * p.length
    return theta, f, it, res, ok


def solve_static(problem: StaticProblem, theta0: np.ndarray | None = None, tol: float = 1e-11,
                 max_iter: int = 30, max_load_steps: int = 200) -> StaticResult:
    """Equilibrium of a static elastica by Newton's method with load continuation.

    Parameters
    ----------
    problem : StaticProblem
    theta0 : ndarray, shape (N,), optional
        Initial guess (radians); default: the unloaded shape (straight, or
        the held chord for a held right end).
    tol : float
        Convergence tolerance on the moment balance, relative to the load scale.
    max_iter : int
        Newton iterations per load step.
    max_load_steps : int
        Upper bound on continuation steps.

    Returns
    -------
    StaticResult

    Raises
    ------
    SimulationError
        When continuation cannot reach the full load.

    Examples
    --------
    >>> r = solve_static(StaticProblem(length=1.0, segments=400, weight=1.0))
    >>> round(-r.tip[1], 4)
    0.1235
    """
    p = problem
    n = p.segments
    target = p.held_position()
    f = np.zeros(2)
    if theta0 is None:
        if target is not None:
            theta = np.full(n, float(np.arctan2(target[1], target[0])))
            d = float(np.hypot(*target))
            if d < p.length * (1 - 1e-12):
                # a symmetric arch shape with the right chord length as a start
                a = _arch_amplitude(d / p.length)
                theta = theta + (-a if p.weight > 0 else a) * np.cos(np.pi * (np.arange(n) + 0.5) / n)
        else:
            theta = np.full(n, p.left_angle if p.left == "clamped" else 0.0)
        lam, dlam = 0.0, 1.0
        # solve the unloaded problem first (held ends may need it)
        theta, f, it0, _, ok = _newton(p, theta, f, 0.0, target, tol, max_iter)
        if not ok and target is not None:
            raise SimulationError("static solve: no unloaded equilibrium found for the held right end "
                                  f"at {tuple(target)}")
    else:
        theta = np.asarray(theta0, dtype=float).copy()
        if theta.shape != (n,):
            raise ParameterError(f"theta0 must have shape ({n},), got {theta.shape}")
        lam, dlam, it0 = 0.0, 1.0, 0
        th1, f1, it1, _, ok = _newton(p, theta.copy(), f.copy(), 1.0, target, tol, max_iter)
        it0 += it1
        if ok:
            lam, theta, f = 1.0, th1, f1
    iters, steps = it0, 0
    while lam < 1.0:
        if steps >= max_load_steps or dlam < 1e-6:
            raise SimulationError(f"static solve: load continuation stalled at {lam:.4g} of the load "
                                  f"({steps} steps); the load may exceed what the strip can carry")
        trial = min(1.0, lam + dlam)
        th1, f1, it, _, ok = _newton(p, theta.copy(), f.copy(), trial, target, tol, max_iter)
        iters += it
        if ok:
            lam, theta, f = trial, th1, f1
            steps += 1
            dlam = min(1.0, dlam * (2.0 if it < 6 else 1.0))
        else:
            dlam *= 0.5
    g, ab, jac, cval = _system(p, theta, f, 1.0, target)
    res = float(np.max(np.abs(g))) / p.ds
    return StaticResult(theta=theta, x=_positions(theta, p.ds), s=np.linspace(0, p.length, n + 1),
                        energy=_energy(p, theta), reaction=None if target is None else f.copy(),
                        iterations=iters, load_steps=max(steps, 1), residual=res,
                        stable=_hessian_stable(ab, jac), problem=p)


def _arch_amplitude(ratio: float) -> float:
    """Amplitude a of theta = a cos(pi s/L) whose chord is ``ratio`` L (J0(a) = ratio)."""
    from scipy.special import j0
    from scipy.optimize import brentq
    if ratio >= 1:
        return 0.0
    return float(brentq(lambda a: j0(a) - ratio, 0.0, 2.404825557695773))


def richardson(coarse: np.ndarray | float, fine: np.ndarray | float, order: float = 2.0, ratio: float = 2.0):
    """Richardson extrapolation of two results at steps ``h`` and ``h/ratio``.

    ``fine + (fine - coarse) / (ratio**order - 1)``; removes the leading
    ``O(h**order)`` error term.
    """
    coarse = np.asarray(coarse, dtype=float)
    fine = np.asarray(fine, dtype=float)
    return fine + (fine - coarse) / (ratio ** order - 1.0)


def tip_quantities(res: StaticResult) -> np.ndarray:
    """``(w/L, u/L, tip angle)`` of a cantilever: deflection down, shortening, -theta(L)."""
    L = res.problem.length
    return np.array([-res.tip[1] / L, res.tip[0] / L - 1.0, -res.tip_angle])


def cantilever_tip(beta: float = 0.0, alpha: float = 0.0, segments: int = 400, extrapolate: bool = True) -> np.ndarray:
    """Tip of a clamped cantilever (L = B = 1) under weight beta and a tip load alpha (downward).

    Returns ``(w/L, u/L, tip angle)``; with ``extrapolate`` the Richardson
    extrapolation of ``segments`` and ``2 * segments``.
    """
    pr = StaticProblem(length=1.0, segments=segments, weight=beta, tip_force=(0.0, -alpha))
    a = tip_quantities(solve_static(pr))
    if not extrapolate:
        return a
    pr2 = StaticProblem(length=1.0, segments=2 * segments, weight=beta, tip_force=(0.0, -alpha))
    b = tip_quantities(solve_static(pr2))
    return richardson(a, b)
