"""Run a scene: adaptive implicit time stepping, contact, events, outputs.

See :mod:`pipeline.sim.integrator` for the step and docs/sim.md for the
definitions (energy, encapsulation, events).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import SimulationError
from pipeline.geometry import ENCAPSULATION_THRESHOLD, classify, encapsulation_of, wet_polyline
from pipeline.progress import progress as progress_bar
from pipeline.sim import contact as ct
from pipeline.sim import forces as fmod
from pipeline.sim import rod
from pipeline.sim.integrator import Stepper, StepFailed, constraint_error, project_positions
from pipeline.sim.scene import Scene

def encapsulation(q: np.ndarray, S1: float, S2: float, A: float, ds: float | None = None) -> float:
    """How far the wet strip wraps the drop: the angle swept by the wet part of the strip
    (x(S1) -> nodes -> x(S2)) around the centroid of the liquid, over 2 pi, clipped to [0, 1]
    (:func:`pipeline.geometry.encapsulation_of`, the definition shared with the tracker).

    Parameters
    ----------
    q : ndarray, shape (N+1, 2)
        Strip nodes.
    S1, S2, A : float
        Wet zone (arc lengths) and liquid area.
    ds : float, optional
        Segment length (default: from the polyline).

    Returns
    -------
    float
        About 0.5 for a flat strip under a flat cap (the wet strip is seen under
        half a turn), 1 when the strip closes around the drop (the interface
        seen under a vanishing angle).
    """
    from pipeline.sim.drop import _check, liquid_centroid

    q, ds = _check(q, S1, S2, A, ds)
    c = liquid_centroid(q, S1, S2, A, ds=ds)
    return encapsulation_of(wet_polyline(q, S1, S2, ds=ds), c)


@dataclass
class SimResult:
    """What a simulation returns (units: l_ec, tau).

    Attributes
    ----------
    t : ndarray, shape (n_out,)
        Output times.
    x : ndarray, shape (n_out, N+1, 2)
        Node positions at the output times.
    v : ndarray, shape (n_out, N+1, 2)
        Node velocities.
    s : ndarray, shape (N+1,)
        Arc length of the nodes.
    contact : ndarray, shape (n_out, 2, 2)
        Contact points x(S1), x(S2) (NaN without drop).
    energy : ndarray, shape (n_out,)
        Kinetic + bending + capillary (+ weight) energy.
    """

    scene: Scene
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    s: np.ndarray
    contact: np.ndarray
    energy: np.ndarray
    final_state: str
    encapsulation: float
    steps: int
    rejected_steps: int
    newton_iterations: int
    wall_time_s: float
    max_constraint_error: float
    energy_drift: float | None
    events: list = field(default_factory=list)
    completed: bool = True

    def summary(self) -> dict:
        """The summary.json content (contracts.md keys + extras)."""
        sc = self.scene
        return {
            "scene": sc.name,
            "final_state": self.final_state,
            "encapsulation": self.encapsulation,
            "encapsulation_definition": "angle swept by the wet strip around the liquid's centroid / (2 pi), "
                                        f"clipped to [0, 1]; encapsulated when >= {ENCAPSULATION_THRESHOLD}",
            "wall_time_s": self.wall_time_s,
            "steps": self.steps,
            "rejected_steps": self.rejected_steps,
            "newton_iterations": self.newton_iterations,
            "max_constraint_error": self.max_constraint_error,
            "energy_drift": self.energy_drift,
            "events": list(self.events),
            "completed": self.completed,
            "simulated_time": float(self.t[-1]),
            "initial_state": sc.initial_state_description() + (", drop centred" if sc.drop is not None
                                                                and sc.drop.center is None else ""),
            "units": "lengths in l_ec, time in tau = l_ec^2 sqrt(mu/B), energies in gamma_hat l_ec",
            "parameters": sc.to_dict(),
        }


class _Run:
    """Mutable state of one run (kept out of the public API)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        st = scene.strip
        self.N = st.segments
        self.ds = st.ds
        self.m = fmod.lumped_masses(self.N, self.ds)
        self.components = fmod.build(scene)
        kinds = {c.name: c for c in self.components}
        self.weight = kinds.get("weight")
        self.drag = kinds.get("drag")
        self.support = kinds.get("support")
        self.cap = kinds.get("capillary")
        self.clamp_left = st.left == "clamped"
        self.clamp_right = st.right == "clamped"
        n = self.N + 1
        self.base_fixed = np.zeros((n, 2), bool)
        if st.left in ("clamped", "pinned"):
            self.base_fixed[0] = True
        if st.right in ("clamped", "pinned"):
            self.base_fixed[-1] = True
        self.stepper = Stepper(self.m, self.ds, 1.0, self.clamp_left, self.clamp_right,
                               self.drag.c if self.drag else 0.0, self.weight.G if self.weight else 0.0,
                               self.cap, max_newton=12, xtol=max(1e-13, 1e-3 * scene.run.tolerance))

    def energy(self, q, v) -> float:
        E = 0.5 * float(np.dot(self.m, (v * v).sum(axis=1)))
        E += rod.bending_energy(q, self.ds, 1.0, self.clamp_left, self.clamp_right)
        for c in self.components:
            E += c.energy(q)
        return E

    def conservative(self) -> bool:
        return self.drag is None and self.support is None


def _no_energy_gain(R, q, v, E_before):
    """Remove from the internal kinetic energy whatever the self-contact correction added.

    The pair impulses are inelastic, but pushing a pair back apart can raise the
    bending/capillary energy a little; the velocities relative to the centre of mass
    are scaled down by the excess (linear momentum unchanged).
    """
    E_after = R.energy(q, v)
    excess = E_after - E_before
    if excess <= 0.0:
        return v
    m = R.m
    if R.base_fixed.any() or R.support is not None:
        vcm = np.zeros(2)           # held nodes: no free translation to keep
    else:
        vcm = (m[:, None] * v).sum(axis=0) / m.sum()
    w = v - vcm
    k_int = 0.5 * float(np.dot(m, (w * w).sum(axis=1)))
    if k_int <= 0.0:
        return v
    f = math.sqrt(max(0.0, k_int - excess) / k_int)
    out = vcm + f * w
    out[R.base_fixed] = 0.0
    return out


def _drop_fits(g, ds) -> bool:
    """False when the cap cannot be built: the contact points (nearly) coincide, phi -> +-2 pi."""
    return g.c >= 1e-6 * ds and abs(g.phi) < 2 * math.pi - 1e-6 and math.isfinite(g.lam)


def _fail(scene, t, what):
    raise SimulationError(f"{what} at t = {t:.6g} tau; the run was stopped (try a smaller run.tolerance "
                          f"or more segments)", source=f"scene {scene.name}")


def simulate(scene: Scene, progress: bool = False) -> SimResult:
    """Simulate a scene from its initial state to ``scene.run.duration``.

    Parameters
    ----------
    scene : Scene
        The scene (dimensionless).
    progress : bool
        Show a progress bar (only for runs over a second).

    Returns
    -------
    SimResult

    Raises
    ------
    SimulationError
        On divergence (non-finite state, energy blow-up, a step that cannot be
        solved even with tiny steps); the message names the scene and time.
    """
    t_wall = time.perf_counter()
    R = _Run(scene)
    run = scene.run
    T = run.duration
    tol = run.tolerance
    n = R.N + 1
    ds = R.ds
    times = run.times()
    q = scene.x0()
    v = scene.v0()
    if R.base_fixed.any():
        v[R.base_fixed] = 0.0
    contact_z = np.zeros(n, bool)
    if R.support is not None:
        contact_z = q[:, 1] <= 1e-12
        q[contact_z, 1] = 0.0
        v[contact_z & (v[:, 1] < 0), 1] = 0.0
    fixed = R.base_fixed.copy()
    fixed[:, 1] |= contact_z
    v = R.stepper.project_velocity(q, v, fixed)
    target = q.copy()

    E0 = R.energy(q, v)
    Emax_dev = 0.0
    Ekin_max = 0.5 * float(np.dot(R.m, (v * v).sum(axis=1)))
    events: list[str] = []
    seen: set[str] = set()
    completed = True

    def event(key, msg):
        if key not in seen:
            seen.add(key)
            events.append(msg)

    out_x = np.full((len(times), n, 2), np.nan)
    out_v = np.full((len(times), n, 2), np.nan)
    out_E = np.full(len(times), np.nan)
    out_c = np.full((len(times), 2, 2), np.nan)
    k_out = 0

    def record(tt, qq, vv):
        nonlocal k_out
        while k_out < len(times) and times[k_out] <= tt + 1e-12 * max(1.0, T):
            out_x[k_out] = qq
            out_v[k_out] = vv
            out_E[k_out] = R.energy(qq, vv)
            if R.cap is not None:
                out_c[k_out] = R.cap.contact_points(qq)
            k_out += 1

    record(0.0, q, v)
    t = 0.0
    if R.cap is not None and not _drop_fits(R.cap.geometry(q), ds):
        event("area", "the drop area could not be fitted at t = 0: the contact points coincide; run stopped")
        completed = False
    h = min(T / 100.0, 0.05 * math.sqrt(tol) * 10.0, times[1] - times[0] if len(times) > 1 else T)
    h = max(h, 1e-8 * T)
    h_min = 1e-12 * max(T, 1.0)
    q_prev = None
    h_prev = None
    lam = np.zeros(n)
    steps = rejected = 0
    max_cerr = constraint_error(q, ds)
    delta_self = 0.5 * ds
    max_pairs = 4 * n
    crossed_before = bool(ct.strip_crosses_itself(q)) if n > 4 else False
    E_cur = E0
    E_scale = max(1.0, abs(E0))
    E_limit = abs(E0) + 10.0 * (abs(E0) + 1.0)
    bar = progress_bar(total=T, desc=f"simulate {scene.name}", unit="tau",
                       bar_format="{l_bar}{bar}| t = {n:.3g}/{total:.3g} tau [{elapsed}<{remaining}]"
                       ) if progress else None
    try:
        while completed and t < T * (1 - 1e-14):
            if steps >= run.max_steps:
                _fail(scene, t, f"more than run.max_steps = {run.max_steps} steps needed")
            # land exactly on the next output time
            nxt = times[k_out] if k_out < len(times) else T
            h = min(h, T - t)
            h_wanted = h
            if nxt > t and t + 1.1 * h >= nxt:
                h = nxt - t
            if q_prev is not None:
                acoef = (q_prev - q + v * h_prev) / (h_prev * h_prev)
                pred = q + v * h + acoef * h * h
            else:
                pred = q + v * h
            # solve with the support's active set
            cz = contact_z.copy()
            ok = True
            for _ in range(8):
                fixed = R.base_fixed.copy()
                fixed[:, 1] |= cz
                tg = target.copy()
                tg[cz, 1] = 0.0
                guess = pred.copy()
                guess[cz, 1] = 0.0
                guess[R.base_fixed] = target[R.base_fixed]
                try:
                    q1, lam1, reaction = R.stepper.solve(q, v, h, guess, lam, fixed, tg)
                except StepFailed:
                    ok = False
                    break
                if R.support is None:
                    break
                below = (~cz) & (q1[:, 1] < 0.0)
                pulling = cz & (reaction[:, 1] < 0.0)
                if not below.any() and not pulling.any():
                    break
                cz = (cz | below) & ~pulling
            if not ok or not np.all(np.isfinite(q1)):
                rejected += 1
                h *= 0.25
                if h < h_min:
                    _fail(scene, t, "the implicit step could not be solved even with a tiny step")
                continue
            # error estimate
            err = float(np.max(np.abs(q1 - pred)))
            if q_prev is not None:
                ratio = (0.25 * err / tol)
                fac = 0.9 * ratio ** (-1.0 / 3.0) if ratio > 0 else 2.0
            else:
                ratio = err / tol
                fac = 0.9 * ratio ** (-0.5) if ratio > 0 else 2.0
            if ratio > 1.0:
                rejected += 1
                h *= max(0.2, min(0.9, fac))
                if h < h_min:
                    _fail(scene, t, "the step size fell below the smallest allowed step")
                continue
            # a step that makes the strip pass through itself is retried smaller, so that
            # self-contact is met before a crossing
            if (run.self_contact and n > 4 and h > 1e-6 * T and ct.strip_crosses_itself(q1)
                    and not crossed_before):
                rejected += 1
                h *= 0.3
                continue
            # a step that brings a node deep into self-contact is retried smaller, so that the
            # contact is met at a shallow penetration
            pairs = np.zeros((0, 6))
            if run.self_contact and n > 4:
                pairs = ct.find_pairs(q1, delta_self, max_pairs)
                if pairs.shape[0] > 0 and pairs[:, 3].min() < 0.5 * delta_self and h > 1e-6 * T:
                    rejected += 1
                    h *= 0.5
                    continue
            v1 = 2.0 * (q1 - q) / h - v
            fixed = R.base_fixed.copy()
            fixed[:, 1] |= cz
            v1[fixed] = 0.0
            v1 = R.stepper.project_velocity(q1, v1, fixed)
            # no force of the model does positive work: a step that gains more energy than the
            # tolerance allows is inaccurate and is retried smaller
            E_trial = R.energy(q1, v1)
            if E_trial > E_cur + tol * E_scale and h > 1e-6 * T:
                rejected += 1
                h *= 0.5
                continue
            # accept
            if R.support is not None:
                q1[cz, 1] = 0.0
            # self-contact
            if run.self_contact and n > 4:
                if pairs.shape[0] > 0:
                    pairs = ct.find_pairs(q1, delta_self, max_pairs)
                if pairs.shape[0] > 0:
                    event("self_contact", f"self-contact at t = {t + h:.4g}: node s = "
                                          f"{pairs[0, 0] * ds:.3g} touches s = {(pairs[0, 1] + pairs[0, 2]) * ds:.3g}")
                    E_before = R.energy(q1, v1)
                    for _ in range(3):
                        ct.apply_pairs(q1, v1, R.m, pairs, delta_self, fixed)
                        try:
                            q1 = project_positions(R.stepper, q1, fixed)
                        except StepFailed:
                            _fail(scene, t + h, "self-contact could not be resolved")
                        v1 = R.stepper.project_velocity(q1, v1, fixed)
                        pairs = ct.find_pairs(q1, delta_self * 0.999, max_pairs)
                        if pairs.shape[0] == 0:
                            break
                    v1 = _no_energy_gain(R, q1, v1, E_before)
                q_prev_ok = True
                crossed_before = bool(ct.strip_crosses_itself(q1))
                if crossed_before:
                    event("self_crossing", f"the strip passed through itself at t = {t + h:.4g}")
            else:
                q_prev_ok = True
            if not (np.all(np.isfinite(q1)) and np.all(np.isfinite(v1))):
                _fail(scene, t + h, "the state became non-finite")
            cerr = constraint_error(q1, ds)
            max_cerr = max(max_cerr, cerr)
            if cerr > 1e-9:
                _fail(scene, t + h, f"segment lengths drifted (relative error {cerr:.2e})")
            E = R.energy(q1, v1)
            if not math.isfinite(E) or E > E_limit:
                _fail(scene, t + h, f"the energy blew up (from {E0:.4g} to {E:.4g})")
            Emax_dev = max(Emax_dev, abs(E - E0))
            E_cur = E
            Ekin_max = max(Ekin_max, 0.5 * float(np.dot(R.m, (v1 * v1).sum(axis=1))))
            # drop events
            if R.cap is not None:
                g = R.cap.geometry(q1)
                if not _drop_fits(g, ds):
                    event("area", f"the drop area could not be fitted at t = {t + h:.4g}: the contact points "
                                  f"met (chord {g.c:.2e}); run stopped")
                    completed = False
                elif math.isfinite(g.r):
                    a2 = math.atan2(g.x2[1] - g.center[1], g.x2[0] - g.center[0])
                    j1 = min(int(R.cap.S1 / ds), R.N - 1)
                    j2 = min(int(R.cap.S2 / ds), R.N - 1)
                    if ct.arc_crosses_strip(q1, g.center[0], g.center[1], abs(g.r), a2, g.phi, j1, j2,
                                            g.x1[0], g.x1[1], g.x2[0], g.x2[1], 1e-3 * ds):
                        event("interface", f"the liquid-air interface crosses the strip at t = {t + h:.4g}")
            q_prev, h_prev = (q, h) if q_prev_ok else (None, None)
            q, v, lam = q1, v1, lam1
            contact_z = cz
            t += h
            steps += 1
            if bar is not None:
                bar.update(h)
            record(t, q, v)
            if not completed:
                break
            h_next = h * min(2.0, max(0.2, fac))
            if fac >= 1.0 and h < h_wanted:
                h_next = max(h_next, h_wanted)
            h = h_next
    finally:
        if bar is not None:
            bar.close()
    if not completed:
        keep = k_out
        times, out_x, out_v, out_E, out_c = times[:keep], out_x[:keep], out_v[:keep], out_E[:keep], out_c[:keep]
        if keep == 0 or times[-1] < t:
            times = np.append(times, t)
            out_x = np.concatenate([out_x, q[None]])
            out_v = np.concatenate([out_v, v[None]])
            out_E = np.append(out_E, R.energy(q, v))
            cpts = R.cap.contact_points(q)[None] if R.cap is not None else np.full((1, 2, 2), np.nan)
            out_c = np.concatenate([out_c, cpts])
    if R.cap is not None:
        enc = encapsulation(q, R.cap.S1, R.cap.S2, R.cap.A, ds=ds)
    else:
        enc = 0.0
    drift = None
    if R.conservative():
        drift = Emax_dev / max(abs(E0), Ekin_max, 1e-300)
    return SimResult(scene=scene, t=times, x=out_x, v=out_v, s=np.linspace(0, scene.strip.length, n),
                     contact=out_c, energy=out_E, final_state=classify(enc), encapsulation=enc, steps=steps,
                     rejected_steps=rejected, newton_iterations=R.stepper.newton_iterations,
                     wall_time_s=time.perf_counter() - t_wall, max_constraint_error=float(max_cerr),
                     energy_drift=drift, events=events, completed=completed)
