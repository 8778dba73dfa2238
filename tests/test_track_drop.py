"""The drop finder: circle fits and the sub-pixel outline (pipeline.track.drop)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.track import artificial as art
from pipeline.track.drop import fit_circle_algebraic, fit_circle_geometric, fit_circle_robust, fit_drop, rough_drop
from pipeline.track.image import make_normalizer


def circle_points(xc, yc, r, n, rng, noise=0.0, arc=2 * np.pi):
    a = rng.uniform(0, arc, n)
    return xc + r * np.cos(a) + rng.normal(0, noise, n), yc + r * np.sin(a) + rng.normal(0, noise, n)


def test_algebraic_and_geometric_fits_are_exact_on_exact_points():
    rng = np.random.default_rng(1)
    x, y = circle_points(12.3, -4.5, 7.7, 40, rng, arc=1.5)   # a short arc: the hard case
    c = fit_circle_algebraic(x, y)
    assert np.allclose(c, (12.3, -4.5, 7.7), atol=1e-8)
    g = fit_circle_geometric(x, y, (c[0] + 0.5, c[1] - 0.3, c[2] * 1.1))
    assert np.allclose(g, (12.3, -4.5, 7.7), atol=1e-8)


def test_robust_fit_rejects_outliers():
    rng = np.random.default_rng(2)
    x, y = circle_points(50.0, 40.0, 30.0, 200, rng, noise=0.05)
    a = np.arctan2(y[:20] - 40, x[:20] - 50)
    push = rng.uniform(3, 8, 20)           # 10 % of the points on specks outside the edge
    x[:20] += push * np.cos(a)
    y[:20] += push * np.sin(a)
    xc, yc, r, keep = fit_circle_robust(x, y)
    assert not keep[:20].any()
    assert abs(r - 30.0) < 0.02 and np.hypot(xc - 50, yc - 40) < 0.02
    # the plain algebraic fit is pulled off by them
    assert abs(fit_circle_algebraic(x, y)[2] - 30.0) > 0.1


def _frame(drop, rng, **kw):
    strip = np.array([[60.0, 200.3], [460.0, 200.3]])
    img = art.render((256, 512), strip, 4.0, drop, support_y=202.3, rng=rng, **kw)
    return art.to_uint8(img)


@pytest.mark.parametrize("bright", [False, True])
def test_drop_fit_subpixel_with_spot_dust_and_noise(bright):
    """Backlit (bright spot inside) and front-lit contrast; a dust speck touching the rim."""
    rng = np.random.default_rng(3)
    errs_r, errs_c = [], []
    for k in range(6):
        x, y, r = 250 + rng.uniform(-3, 3), 90 + rng.uniform(-3, 3), 25 + rng.uniform(0, 10)
        img = _frame((x, y, r), rng, dust=[(x + r + 1.0, y + 3, 1.5), (x - 60, y, 2.0)], bright_features=bright)
        norm = make_normalizer(img, 255)
        assert norm.invert == bright
        f = norm(img)
        allowed = np.zeros(f.shape, bool)
        allowed[:190] = True
        guess = rough_drop(f, allowed)
        assert guess is not None and abs(guess[2] - r) < 0.2 * r
        c = fit_drop(f, guess, blocked=~allowed)
        errs_r.append((c.r - r) / r)
        errs_c.append(np.hypot(c.x - x, c.y - y))
    assert np.max(np.abs(errs_r)) < 0.002          # R within 0.2 %
    assert np.max(errs_c) < 0.05                   # centre within 0.05 px


def test_reflection_below_the_support_does_not_move_the_drop():
    """A mirror image of the drop below the support surface is outside the search zone."""
    rng = np.random.default_rng(4)
    x, y, r = 240.3, 150.2, 30.0
    img = art.render((256, 512), np.array([[60.0, 200.3], [460.0, 200.3]]), 4.0, (x, y, r), rng=rng,
                     support_y=202.3)
    mirror = art.render((256, 512), None, 4.0, (x, 2 * 202.3 - y, r), rng=rng, spot=0)
    img = np.where(np.arange(256)[:, None] > 203, np.minimum(img, mirror), img)
    f = make_normalizer(art.to_uint8(img), 255)(art.to_uint8(img))
    allowed = np.zeros(f.shape, bool)
    allowed[:197] = True
    c = fit_drop(f, rough_drop(f, allowed), blocked=~allowed)
    assert abs(c.r - r) / r < 0.002 and np.hypot(c.x - x, c.y - y) < 0.05


def test_no_drop_gives_none():
    rng = np.random.default_rng(5)
    img = _frame(None, rng, dust=[(100, 50, 1.5)])
    f = make_normalizer(img, 255)(img)
    allowed = np.zeros(f.shape, bool)
    allowed[:190] = True
    assert rough_drop(f, allowed) is None


def test_contact_lines_hold_far_jumps_but_follow_fast_spreading():
    """Continuity of the contact lines: a jump is judged from the prediction prev + damped last motion."""
    from pipeline.track.contact import VELOCITY_DAMPING, contact_velocity, hold_jumps
    # spreading at 10 px/frame per side, max_jump 8 px: held without the motion, followed with it
    track = [(100.0 - 10 * k, 200.0 + 10 * k) for k in range(6)]
    held = track[1]
    for new in track[2:]:
        held = hold_jumps(new, held, 8.0)
    assert held == track[1]                          # stuck: every move exceeds 8 px from the last place
    got = [track[0], track[1]]
    for new in track[2:]:
        got.append(hold_jumps(new, got[-1], 8.0, contact_velocity(got[-1], got[-2])))
    assert got == track
    # a crossing 30 px away (another part of the strip) is held at the prediction
    v = contact_velocity(track[3], track[2])
    assert v == pytest.approx((-10 * VELOCITY_DAMPING, 10 * VELOCITY_DAMPING))
    out = hold_jumps((track[3][0] - 30.0, track[3][1] + 3.0), track[3], 8.0, v)
    assert out[0] == pytest.approx(track[3][0] + v[0]) and out[1] == pytest.approx(track[3][1] + 3.0)
