"""The drop finder on real optics (../shared/data/real): a backlit sphere with its bright centre."""

from __future__ import annotations

import numpy as np

from pipeline.io import open_recording
from pipeline.track.drop import fit_drop, rough_drop
from pipeline.track.image import make_normalizer


def test_ball_radius_constant_and_centre_falling(real_data):
    with open_recording(real_data / "ball_12bit.mraw") as rec:
        frames = [rec.get_frame(i) for i in range(len(rec))]
        full = (1 << rec.bit_depth) - 1
    norm = make_normalizer(frames[0], full)
    assert not norm.invert                         # backlit: dark ball on a bright field
    allowed = np.zeros(frames[0].shape, bool)
    allowed[:300] = True                           # above the surface at the bottom
    circles = []
    for f in frames:
        feat = norm(f)
        c = fit_drop(feat, rough_drop(feat, allowed), blocked=~allowed)
        assert c is not None and c.n_used > 0.8 * c.n_rays and c.rms < 0.5
        circles.append((c.x, c.y, c.r))
    x, y, r = np.array(circles).T
    assert r.max() / r.min() - 1 < 0.01            # constant radius to 1 %
    assert np.all(np.diff(y) > 0)                  # falling: the centre moves down every frame
    assert np.ptp(x) < 1.0                         # and hardly sideways
    # a free fall over 15 frames: rows follow a parabola to within a tenth of a pixel
    t = np.arange(y.size)
    assert np.std(y - np.polyval(np.polyfit(t, y, 2), t)) < 0.1


def test_cine_upper_drop_on_a_fibre_is_a_smooth_circle(real_data):
    """The upper drop on a vertical fibre (real Phantom optics, dark rim): a circle in every frame,
    centred on the fibre, whose radius changes smoothly as the drops below merge into it."""
    with open_recording(real_data / "cine_781.cine") as rec:
        frames = [rec.get_frame(i) for i in range(len(rec))]
        full = (1 << rec.bit_depth) - 1
    norm = make_normalizer(frames[0], full)
    allowed = np.zeros(frames[0].shape, bool)
    allowed[:118] = True                           # above the neck between the two drops
    circles = []
    for f in frames:
        feat = norm(f)
        c = fit_drop(feat, rough_drop(feat, allowed), blocked=~allowed)
        assert c is not None and c.rms < 0.5 and c.n_used > 0.5 * c.n_rays
        circles.append((c.x, c.y, c.r))
    x, y, r = np.array(circles).T
    assert np.ptp(x) < 0.5                         # on the fibre's axis
    assert np.all(np.abs(np.diff(r)) < 0.3)        # no jumps: the same outline every frame
    assert 20 < r.mean() < 40


def test_real_optics_have_no_false_stuck_pixels(real_data):
    """Real 12-bit frames (the backlit ball in MRAW, the drops on a fibre in CINE) are sharp, with
    single-pixel texture of 5-12 % of the range: none of it is taken for a stuck pixel, in any of four
    frames through each recording (a single-frame rule without the neighbourhood test flagged 2-227)."""
    from pipeline.track.image import StuckPixels
    for name in ("ball_12bit.mraw", "cine_781.cine"):
        with open_recording(real_data / name) as rec:
            n, full = len(rec), (1 << rec.bit_depth) - 1
            found = [StuckPixels(rec.get_frame(k), full) for k in (0, n // 3, 2 * n // 3, n - 1)]
        counts = [len(st) + st.line_cols.size for st in found]
        assert counts == [0, 0, 0, 0], (name, counts)     # no pixel, and no sensor column either
