"""Implicit time stepping of the constrained discrete elastica.

Maximal coordinates: node positions ``q`` (shape ``(N+1, 2)``), lumped masses
``m`` (``ds`` inside, ``ds/2`` at the end nodes), segment-length constraints
``g_i = (|e_i|^2 - ds^2) / (2 ds) = 0`` with multipliers ``lam_i`` (the
tensions).  One step of size ``h`` is the constrained implicit midpoint rule::

    v_half = (q1 - q0) / h,   q_mid = (q0 + q1) / 2
    (2 / h^2) M (q1 - q0 - h v0) = F(q_mid, v_half) - G(q_mid)^T lam
    g(q1) = 0
    v1 = 2 v_half - v0, then projected on G(q1) v1 = 0.

Because ``g`` is quadratic, ``g(q1) - g(q0) = G(q_mid) (q1 - q0)`` exactly, so
the tensions do no work; the scheme conserves linear momentum exactly and
energy to O(h^2) without drift, is A-stable (no ``dt ~ ds^2`` limit) and
second order.  Newton's method solves each step on the banded KKT system
(unknowns interleaved ``x_k, z_k, lam_k``, bandwidth 7, O(N) per iteration).
The drop's non-local coupling (through A0 and the chord) is kept out of the
Jacobian: it is small (O(ds) per entry) and Newton converges on the banded
part alone.

Step-size control: the predictor is the quadratic through ``q_{-1}, q0`` with
slope ``v0`` at ``t0``; ``|q1 - q_pred|`` is an O(h^3) estimate of the local
error.  The step is accepted when ``max |q1 - q_pred| / 4 <= tol`` and the
next step is ``h * clip(0.9 (tol / err)^(1/3), 0.2, 2)``.

Fixed coordinates (clamped or pinned ends, nodes resting on the support)
replace their Newton rows by identity rows.  Support contact is an active
set: a node that would go below z = 0 is held at z = 0 in the step (the
reaction does no positive work: the contact is inelastic), its normal
velocity is removed, and it is released when the reaction would pull it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pipeline.sim import drop as dropmod
from pipeline.sim import rod
from pipeline.sim.banded import solve_banded_pivot

U = 7  # half bandwidth of the KKT system


@njit(cache=True)
def assemble(q0, v0, q1, lam, h, m, ds, B, clamp_left, clamp_right, drag, gravity, fixed, target,
             capgrad, ab, R):
    """Residual R and banded Jacobian ab of one implicit-midpoint step.

    q0, v0, q1: (n, 2); lam: (n,) (last entry unused); m: (n,); fixed: (n, 2) bool;
    target: (n, 2) values of the fixed coordinates; capgrad: (n, 2) gradient of the
    capillary energy at q_mid (zero without drop); ab: (2U+1, 3n); R: (3n,).
    """
    n = q0.shape[0]
    ab[:, :] = 0.0
    qm = 0.5 * (q0 + q1)
    # bending: gradient at q_mid, Hessian (times 1/2) at q_mid
    G = np.zeros((n, 2))
    rod._add_grad(qm, ds, B, clamp_left, clamp_right, 1.0, G)
    rod._add_hess(qm, ds, B, clamp_left, clamp_right, 0.5, ab, U, 3)
    c2h = 2.0 / (h * h)
    for k in range(n):
        for c in range(2):
            r = 3 * k + c
            val = c2h * m[k] * (q1[k, c] - q0[k, c] - h * v0[k, c]) + G[k, c] + capgrad[k, c]
            val += drag * m[k] * (q1[k, c] - q0[k, c]) / h
            if c == 1:
                val += gravity * m[k]
            R[r] = val
            ab[U, r] += c2h * m[k] + drag * m[k] / h
    # constraints
    for i in range(n - 1):
        emx = qm[i + 1, 0] - qm[i, 0]
        emz = qm[i + 1, 1] - qm[i, 1]
        e1x = q1[i + 1, 0] - q1[i, 0]
        e1z = q1[i + 1, 1] - q1[i, 1]
        li = lam[i]
        col = 3 * i + 2
        # G(q_mid)^T lam in node rows
        R[3 * (i + 1)] += li * emx / ds
        R[3 * (i + 1) + 1] += li * emz / ds
        R[3 * i] -= li * emx / ds
        R[3 * i + 1] -= li * emz / ds
        # d/dlam
        ab[U + 3 * (i + 1) - col, col] += emx / ds
        ab[U + 3 * (i + 1) + 1 - col, col] += emz / ds
        ab[U + 3 * i - col, col] -= emx / ds
        ab[U + 3 * i + 1 - col, col] -= emz / ds
        # d/dq1 of lam G(q_mid)^T: (1/2) lam / ds [[I, -I], [-I, I]]
        w = 0.5 * li / ds
        for c in range(2):
            a = 3 * i + c
            b = 3 * (i + 1) + c
            ab[U, a] += w
            ab[U, b] += w
            ab[U + a - b, b] -= w
            ab[U + b - a, a] -= w
        # constraint row
        R[col] = 0.5 * (e1x * e1x + e1z * e1z - ds * ds) / ds
        ab[U + col - 3 * (i + 1), 3 * (i + 1)] += e1x / ds
        ab[U + col - 3 * (i + 1) - 1, 3 * (i + 1) + 1] += e1z / ds
        ab[U + col - 3 * i, 3 * i] -= e1x / ds
        ab[U + col - 3 * i - 1, 3 * i + 1] -= e1z / ds
    # unused multiplier slot of the last node
    last = 3 * (n - 1) + 2
    R[last] = lam[n - 1]
    for d in range(-U, U + 1):
        cc = last - d
        if 0 <= cc < 3 * n:
            ab[U + d, cc] = 0.0
    ab[U, last] = 1.0
    # fixed coordinates: identity rows
    for k in range(n):
        for c in range(2):
            if fixed[k, c]:
                r = 3 * k + c
                R[r] = q1[k, c] - target[k, c]
                for d in range(-U, U + 1):
                    cc = r - d
                    if 0 <= cc < 3 * n:
                        ab[U + d, cc] = 0.0
                ab[U, r] = 1.0


@njit(cache=True)
def assemble_projection(q, v, m, ds, fixed, ab, R):
    """KKT system of the velocity projection: min |w - v|_M s.t. G(q) w = 0, fixed w = 0.

    Unknowns interleaved (w_x, w_z, mu) per node; tridiagonal-in-blocks (bandwidth 3 < U).
    """
    n = q.shape[0]
    ab[:, :] = 0.0
    for k in range(n):
        for c in range(2):
            r = 3 * k + c
            ab[U, r] = m[k]
            R[r] = m[k] * v[k, c]
    for i in range(n - 1):
        ex = (q[i + 1, 0] - q[i, 0]) / ds
        ez = (q[i + 1, 1] - q[i, 1]) / ds
        col = 3 * i + 2
        ab[U + 3 * (i + 1) - col, col] = ex
        ab[U + 3 * (i + 1) + 1 - col, col] = ez
        ab[U + 3 * i - col, col] = -ex
        ab[U + 3 * i + 1 - col, col] = -ez
        ab[U + col - 3 * (i + 1), 3 * (i + 1)] = ex
        ab[U + col - 3 * (i + 1) - 1, 3 * (i + 1) + 1] = ez
        ab[U + col - 3 * i, 3 * i] = -ex
        ab[U + col - 3 * i - 1, 3 * i + 1] = -ez
        R[col] = 0.0
    last = 3 * (n - 1) + 2
    ab[U, last] = 1.0
    R[last] = 0.0
    for k in range(n):
        for c in range(2):
            if fixed[k, c]:
                r = 3 * k + c
                for d in range(-U, U + 1):
                    cc = r - d
                    if 0 <= cc < 3 * n:
                        ab[U + d, cc] = 0.0
                ab[U, r] = 1.0
                R[r] = 0.0


@njit(cache=True)
def constraint_error(q, ds):
    """max_i | |e_i| - ds | / ds."""
    err = 0.0
    for i in range(q.shape[0] - 1):
        ex = q[i + 1, 0] - q[i, 0]
        ez = q[i + 1, 1] - q[i, 1]
        e = abs(math.sqrt(ex * ex + ez * ez) - ds) / ds
        if e > err:
            err = e
    return err


@njit(cache=True)
def newton(q0, v0, guess, lam0, h, m, ds, B, clamp_left, clamp_right, drag, gravity, fixed, target,
           has_cap, S1, S2, A, max_iter, ab, R, capgrad, xtol):
    """Newton iterations of one step, all in compiled code.

    Returns (q1, lam, iterations, status): status 0 converged, 1 not converged,
    2 non-finite or singular.
    """
    n = q0.shape[0]
    q1 = guess.copy()
    lam = lam0.copy()
    scale = 1.0
    for k in range(n):
        for c in range(2):
            if abs(q0[k, c]) > scale:
                scale = abs(q0[k, c])
    dq = 0.0
    for it in range(max_iter):
        capgrad[:, :] = 0.0
        if has_cap:
            dropmod._add_gradient(0.5 * (q0 + q1), ds, S1, S2, A, 1.0, capgrad)
        assemble(q0, v0, q1, lam, h, m, ds, B, clamp_left, clamp_right, drag, gravity, fixed, target,
                 capgrad, ab, R)
        for i in range(R.shape[0]):
            R[i] = -R[i]
        d = solve_banded_pivot(ab, U, R)
        dq = 0.0
        for k in range(n):
            for c in range(2):
                v = d[3 * k + c]
                if not np.isfinite(v):
                    return q1, lam, it + 1, 2
                q1[k, c] += v
                if abs(v) > dq:
                    dq = abs(v)
            lam[k] += d[3 * k + 2]
        if dq <= xtol * scale and constraint_error(q1, ds) < 1e-12:
            return q1, lam, it + 1, 0
    if constraint_error(q1, ds) < 1e-10 and dq <= 1e-9 * scale:
        return q1, lam, max_iter, 0
    return q1, lam, max_iter, 1


class StepFailed(Exception):
    """Newton did not converge (the caller shrinks the step)."""


class Stepper:
    """The implicit-midpoint step with Newton on the banded KKT system.

    Parameters
    ----------
    m : ndarray, shape (n,)
        Lumped node masses.
    ds, B : float
        Segment length and bending stiffness.
    clamp_left, clamp_right : bool
        Clamped ends (bending ghost terms).
    drag, gravity : float
        Drag per unit mass and gravity (0 when absent).
    capillary : object or None
        Has ``add_gradient(q, G)`` adding the capillary energy gradient.
    max_newton : int
        Newton iterations before the step is declared failed.
    xtol : float
        Newton stops when the largest position update is below ``xtol * max(1, |q|)``
        and the segment lengths hold to 1e-12.
    """

    def __init__(self, m, ds, B, clamp_left, clamp_right, drag, gravity, capillary, max_newton=12, xtol=1e-13):
        self.m = m
        self.ds = float(ds)
        self.B = float(B)
        self.cl = bool(clamp_left)
        self.cr = bool(clamp_right)
        self.drag = float(drag)
        self.gravity = float(gravity)
        self.capillary = capillary
        self.max_newton = max_newton
        self.xtol = float(xtol)
        n = m.shape[0]
        self.n = n
        self.ab = np.zeros((2 * U + 1, 3 * n))
        self.R = np.zeros(3 * n)
        self.capgrad = np.zeros((n, 2))
        self.newton_iterations = 0

    def solve(self, q0, v0, h, guess, lam, fixed, target):
        """Solve one step.  Returns (q1, lam, reaction) where reaction (n, 2) is the force
        needed to hold the fixed coordinates (zero elsewhere)."""
        n = self.n
        cap = self.capillary
        q1, lam, its, status = newton(q0, v0, guess, lam, h, self.m, self.ds, self.B, self.cl, self.cr,
                                      self.drag, self.gravity, fixed, target, cap is not None,
                                      cap.S1 if cap is not None else 0.0, cap.S2 if cap is not None else 0.0,
                                      cap.A if cap is not None else 0.0, self.max_newton, self.ab, self.R,
                                      self.capgrad, self.xtol)
        self.newton_iterations += its
        if status == 2:
            raise StepFailed("non-finite Newton update or singular matrix")
        if status == 1:
            raise StepFailed("Newton did not converge")
        # reactions at the fixed coordinates: the original residual there
        reaction = np.zeros((n, 2))
        if fixed.any():
            free = np.zeros_like(fixed)
            self.capgrad[:] = 0.0
            if self.capillary is not None:
                self.capillary.add_gradient(0.5 * (q0 + q1), self.capgrad)
            assemble(q0, v0, q1, lam, h, self.m, self.ds, self.B, self.cl, self.cr, self.drag, self.gravity,
                     free, target, self.capgrad, self.ab, self.R)
            reaction[fixed] = self.R.reshape(n, 3)[:, :2][fixed]
        return q1, lam, reaction

    def project_velocity(self, q, v, fixed):
        """Mass-weighted projection of v on the constraint tangent space (fixed coords zero)."""
        assemble_projection(q, v, self.m, self.ds, fixed, self.ab, self.R)
        w = solve_banded_pivot(self.ab, U, self.R)
        return w.reshape(self.n, 3)[:, :2].copy()


def project_positions(stepper: Stepper, q: np.ndarray, fixed: np.ndarray, iters: int = 20) -> np.ndarray:
    """Closest (mass-weighted) positions with exact segment lengths, fixed coordinates kept.

    Newton on ``min |dq|_M s.t. g(q + dq) = 0`` (banded KKT, O(N) per iteration).
    """
    q = q.copy()
    n = stepper.n
    zero = np.zeros_like(q)
    for _ in range(iters):
        if constraint_error(q, stepper.ds) < 1e-13:
            return q
        assemble_projection(q, zero, stepper.m, stepper.ds, fixed, stepper.ab, stepper.R)
        e = np.diff(q, axis=0)
        stepper.R[2:3 * (n - 1):3] = -0.5 * ((e ** 2).sum(axis=1) - stepper.ds ** 2) / stepper.ds
        d = solve_banded_pivot(stepper.ab, U, stepper.R)
        q += d.reshape(n, 3)[:, :2]
    if constraint_error(q, stepper.ds) > 1e-10:
        raise StepFailed("position projection did not converge")
    return q
