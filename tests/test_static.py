"""Static elastica solver against closed forms (physics.md section 7), convergence order, stability."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ParameterError
from pipeline.sim.static import (StaticProblem, cantilever_tip, richardson, solve_static,
                                 tip_quantities, _energy)

# physics.md section 7 (computed from closed forms, printed to 5 decimals)
HEAVY = {1: (0.12347, -0.00875, 0.16512), 2: (0.23851, -0.03311, 0.32159),
         5: (0.49591, -0.15334, 0.69700), 10: (0.70020, -0.34365, 1.05264)}
TIP = {1: (0.30172, -0.05643), 2: (0.49346, -0.16064), 10: (0.81061, -0.55500)}
HALF_DIGIT = 0.5e-5


@pytest.mark.parametrize("beta", sorted(HEAVY))
def test_heavy_cantilever_matches_table_to_every_printed_digit(beta):
    got = cantilever_tip(beta=beta, segments=400)
    assert np.all(np.abs(got - np.array(HEAVY[beta])) <= HALF_DIGIT + 1e-7), (got, HEAVY[beta])


@pytest.mark.parametrize("alpha", sorted(TIP))
def test_tip_load_matches_bisshopp_drucker(alpha):
    got = cantilever_tip(alpha=alpha, segments=400)[:2]
    assert np.all(np.abs(got - np.array(TIP[alpha])) <= HALF_DIGIT + 1e-7), (got, TIP[alpha])


def test_second_order_convergence_and_1e8_at_fine_resolution():
    ref = cantilever_tip(beta=10, segments=1600)              # Richardson of 1600 / 3200
    errs = [np.max(np.abs(tip_quantities(solve_static(StaticProblem(segments=n, weight=10))) - ref))
            for n in (50, 100, 200, 400)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.05), orders
    # the extrapolated values have converged to 1e-8
    coarser = cantilever_tip(beta=10, segments=800)
    assert np.max(np.abs(coarser - ref)) < 1e-8


def test_small_load_matches_linear_beam_theory():
    beta = 1e-4                                                 # w = q L^4 / (8 B), theta = q L^3 / (6 B)
    w, u, ang = cantilever_tip(beta=beta, segments=200)
    assert w == pytest.approx(beta / 8, rel=1e-4)
    assert ang == pytest.approx(beta / 6, rel=1e-4)
    assert abs(u) < beta ** 2


def test_equilibrium_is_stationary_point_of_the_energy():
    p = StaticProblem(segments=60, weight=5.0, tip_force=(0.3, -1.0))
    r = solve_static(p)
    rng = np.random.default_rng(1)
    v = rng.standard_normal(60)
    e0 = _energy(p, r.theta)
    d1 = _energy(p, r.theta + 1e-3 * v) - e0
    d2 = _energy(p, r.theta + 1e-4 * v) - e0
    assert d1 > 0 and d2 > 0                          # a minimum (stable)
    assert d1 / d2 == pytest.approx(100.0, rel=0.01)  # no first-order change: purely quadratic
    assert r.stable


def test_euler_buckling_load_separates_stable_and_unstable_straight_cantilever():
    crit = np.pi ** 2 / 4                         # clamped-free Euler load, B = L = 1
    below = solve_static(StaticProblem(segments=200, tip_force=(-0.95 * crit, 0.0)))
    above = solve_static(StaticProblem(segments=200, tip_force=(-1.05 * crit, 0.0)))
    assert np.allclose(below.theta, 0) and np.allclose(above.theta, 0)
    assert below.stable and not above.stable


def test_pinned_pinned_heavy_strip_reactions_balance_the_weight():
    q = 5.0
    r = solve_static(StaticProblem(segments=200, left="pinned", right="pinned", right_position=(0.8, 0.0),
                                   weight=q))
    assert np.allclose(r.tip, (0.8, 0.0), atol=1e-12)
    assert r.reaction[1] == pytest.approx(q / 2, rel=1e-10)    # symmetric: half of q L
    z = r.x[:, 1]
    assert np.allclose(z, z[::-1], atol=1e-9)                 # mirror symmetric sag
    assert z.min() < -0.2 and r.stable


def test_large_load_needs_and_gets_continuation():
    r = solve_static(StaticProblem(segments=200, weight=200.0))
    w, u, ang = tip_quantities(r)
    assert 0.0 < np.pi / 2 - ang < 0.2            # hangs nearly vertically
    assert r.residual < 1e-6


def test_richardson_removes_second_order_term():
    f = lambda h: 3.0 + 2.0 * h ** 2 + h ** 4
    assert abs(richardson(f(0.1), f(0.05)) - 3.0) < 3e-5 < abs(f(0.05) - 3.0) / 100


@pytest.mark.parametrize("kw", [dict(length=-1), dict(segments=1), dict(left="free"), dict(right="glued"),
                                dict(right="pinned", tip_force=(0, 1)), dict(right="pinned", right_position=(2, 0)),
                                dict(weight=float("nan"))])
def test_bad_problems_are_refused(kw):
    with pytest.raises(ParameterError):
        StaticProblem(**kw)


def test_wrong_initial_guess_shape_is_refused():
    with pytest.raises(ParameterError, match="theta0"):
        solve_static(StaticProblem(segments=50, weight=1.0), theta0=np.zeros(49))
