"""Dynamics of the discrete elastica: conservation laws, closed forms, convergence, contact."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import curve_fit

from pipeline.errors import SimulationError
from pipeline.sim import Drop, Forces, Run, Scene, Strip, simulate
from pipeline.sim.forces import lumped_masses

# physics.md section 7, heavy cantilever beta = 10
W10, U10 = 0.70020, -0.34365


def test_energy_and_momentum_are_conserved_without_drag_support_gravity():
    sc = Scene(strip=Strip(4.6, 100), drop=Drop(1.5, 2.5), run=Run(8.4, 1e-5, self_contact=False),
               name="fig5-free")
    r = simulate(sc)
    E = r.energy
    assert r.t[-1] == pytest.approx(8.4)
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-6
    assert r.energy_drift is not None and r.energy_drift < 1e-6
    # the strip moved a lot: kinetic energy went through a sizeable fraction of E
    m = lumped_masses(100, sc.strip.ds)
    kin = 0.5 * np.einsum("k,tkc->t", m, r.v ** 2)
    assert kin.max() > 0.05 * E[0]
    P = np.einsum("k,tkc->tc", m, r.v)               # linear momentum (zero at rest)
    assert np.abs(P).max() < 1e-9
    com = np.einsum("k,tkc->tc", m, r.x) / m.sum()    # centre of mass stays put
    assert np.abs(com - com[0]).max() < 1e-9
    assert r.max_constraint_error < 1e-9


def _cantilever(N, tol=1e-6, duration=10.0):
    sc = Scene(strip=Strip(1.0, N, left="clamped"), forces=Forces(gravity=10.0, drag=5.0),
               run=Run(duration, tol, n_output=11), name=f"cantilever-{N}")
    r = simulate(sc)
    tip = r.x[-1, -1]
    return r, tip[0] - 1.0, -tip[1]


def test_heavy_cantilever_static_tip_and_second_order_convergence():
    r, u, w = _cantilever(100)
    assert abs(w - W10) < 1e-4 and abs(u - U10) < 1e-4
    assert np.abs(r.x[-1] - r.x[-2]).max() < 1e-6   # at rest: the shape no longer moves
    assert r.max_constraint_error < 1e-9
    errs = []
    for N in (8, 16, 32):
        _, u, w = _cantilever(N)
        errs.append(math.hypot(u - U10, w - W10))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 1.7) & (orders < 2.4)), (errs, orders)


def test_cantilever_first_frequency():
    L, N = 1.0, 50
    b = 1.8751040687
    s = np.linspace(0, L, N + 1)
    sig = (math.cosh(b) + math.cos(b)) / (math.sinh(b) + math.sin(b))
    shape = np.cosh(b * s) - np.cos(b * s) - sig * (np.sinh(b * s) - np.sin(b * s))
    eps = 1e-4
    omega = b ** 2                              # sqrt(B / (mu L^4)) = 1
    T = 2 * math.pi / omega
    sc = Scene(strip=Strip(L, N, left="clamped"), run=Run(2 * T, 1e-9, n_output=241),
               initial_v=np.column_stack([np.zeros_like(s), eps * shape]), name="vibration")
    r = simulate(sc)
    z = r.x[:, -1, 1]
    (amp, om), _ = curve_fit(lambda t, a, w: a * np.sin(w * t), r.t, z, p0=[eps * 2 / omega, omega * 1.01])
    assert abs(om / omega - 1) < 1e-3
    assert abs(amp) == pytest.approx(2 * eps / omega, rel=0.05)   # the tip amplitude of the mode


def _fig5(delta, drag):
    sc = Scene(strip=Strip(4.6, 100), drop=Drop(1.5, delta), forces=Forces(drag=drag), run=Run(8.4),
               name=f"fig5-{delta}")
    return simulate(sc)


def test_fig5_small_spreading_ends_open():
    r = _fig5(2.5, 1.04)
    assert r.final_state == "open"
    assert r.energy[-1] < r.energy[0]            # drag dissipates
    assert r.max_constraint_error < 1e-9


def test_fig5_selection_by_spreading_at_weak_drag():
    # Drag 1.04 (l_ec / L)^2: Delta = 2.5 stays open, Delta = 4 closes around the drop
    # and the strip's ends touch (self-contact, not crossing).
    drag = 1.04 / 4.6 ** 2
    r_open = _fig5(2.5, drag)
    r_enc = _fig5(4.0, drag)
    assert r_open.final_state == "open"
    assert r_enc.final_state == "encapsulated"
    assert r_enc.encapsulation > r_open.encapsulation + 0.2
    assert any(e.startswith("self-contact") for e in r_enc.events)
    assert not any("passed through itself" in e for e in r_enc.events)
    # drag and inelastic self-contact: the energy never grows
    assert np.all(np.diff(r_enc.energy) <= 1e-9 * r_enc.energy[0])
    assert r_enc.max_constraint_error < 1e-9


def test_strip_dropped_on_support_comes_to_rest_without_penetration_or_energy_gain():
    N, L = 60, 3.0
    s = np.linspace(0, L, N + 1)
    ang = 0.15
    x0 = np.column_stack([s * math.cos(ang), 0.4 + s * math.sin(ang)])
    sc = Scene(strip=Strip(L, N), forces=Forces(gravity=5.0, support=True), run=Run(8.0, n_output=161),
               initial_x=x0, name="drop-on-support")
    r = simulate(sc)
    assert r.x[:, :, 1].min() >= -1e-12               # never below the support
    E = r.energy
    assert np.all(E <= E[0] * (1 + 1e-9))             # contact never adds energy
    assert np.all(np.diff(E) <= 1e-9 * E[0])          # no energy gain between outputs either
    assert np.abs(r.x[-1, :, 1]).max() < 1e-9          # lies flat on the support
    assert np.abs(r.v[-1]).max() < 1e-6               # at rest
    assert E[-1] < 1e-6 * E[0]
    assert r.max_constraint_error < 1e-9


def test_divergence_stops_with_a_message_naming_scene_and_time():
    sc = Scene(strip=Strip(1.0, 10), forces=Forces(gravity=1.0), run=Run(1.0, max_steps=3), name="tiny")
    with pytest.raises(SimulationError, match=r"scene tiny.*t = "):
        simulate(sc)


def test_steps_are_set_by_accuracy_not_by_the_mesh():
    steps = {}
    for N in (50, 400):
        sc = Scene(strip=Strip(4.6, N), drop=Drop(1.5, 4.0), forces=Forces(drag=1.04), run=Run(3.0, n_output=2),
                   name=f"mesh-{N}")
        steps[N] = simulate(sc).steps
    # an explicit scheme would need 64 times more steps on the 8 times finer mesh
    assert steps[400] < 2 * steps[50], steps


def test_the_tolerance_controls_the_time_error():
    def final(tol):
        sc = Scene(strip=Strip(4.6, 40), drop=Drop(1.5, 4.0), forces=Forces(drag=1.04), run=Run(3.0, tol, n_output=2),
                   name="tol")
        r = simulate(sc)
        return r.x[-1], r.steps
    ref, _ = final(1e-9)
    errs, steps = [], []
    for tol in (1e-3, 1e-5, 1e-7):
        x, n = final(tol)
        errs.append(np.abs(x - ref).max())
        steps.append(n)
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] < 1e-3 and errs[2] < 1e-5
    assert steps[0] < steps[1] < steps[2]


def test_pinned_strip_swings_down_and_hangs_straight():
    sc = Scene(strip=Strip(1.0, 20, left="pinned"), forces=Forces(gravity=10.0, drag=5.0),
               run=Run(12.0, 1e-5, n_output=3), name="pendulum")
    r = simulate(sc)
    x = r.x[-1]
    np.testing.assert_allclose(x[0], [0.0, 0.0], atol=1e-14)           # the pin holds
    np.testing.assert_allclose(x[:, 0], 0.0, atol=1e-4)                # hangs straight down
    np.testing.assert_allclose(x[:, 1], -np.linspace(0, 1, 21), atol=1e-4)
