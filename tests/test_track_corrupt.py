"""A corrupt frame (decoding or transfer error) is skipped and the tracking goes on from the last good one.

The strip is followed from frame to frame: a garbled frame tracked as any
other bends the centreline onto the garbage, and the frames after it start
from there (before the check: 40-56 px RMS for the rest of the recording).
"""

from __future__ import annotations

import numpy as np
import pytest

import pipeline.track.image as image
from pipeline.bench.track import TARGETS, grid_point, track_synthetic
from pipeline.synth import render_frames
from pipeline.track.image import LocalRange, departure
from pipeline.track.tracker import CORRUPT_RUN_MAX, _feature_frames

BAD = 25   # the open fold is turning here


def _garble(frame: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    f = frame.copy()
    h, w = f.shape
    if kind == "noise":        # the whole frame random
        f = rng.integers(0, 256, f.shape).astype(f.dtype)
    elif kind == "band":       # a band of garbage rows across the strip
        r0 = int(0.55 * h)
        f[r0:r0 + h // 6] = rng.integers(0, 256, (h // 6, w)).astype(f.dtype)
    elif kind == "tiles":      # 16 x 16 blocks of a wrong, dark value, about 4 % of the frame
        for _ in range(int(0.04 * h * w / 256)):
            r, c = rng.integers(0, h - 16), rng.integers(0, w - 16)
            f[r:r + 16, c:c + 16] = rng.choice([0, 60])
    return f


@pytest.fixture(scope="module")
def recording():
    sc, op = grid_point("backlit", "fold-open")
    return sc, op, list(render_frames(sc, op, seed=3))


@pytest.mark.parametrize("kind", ["noise", "band", "tiles"])
def test_corrupt_frame_is_skipped_and_the_rest_meets_every_target(recording, kind):
    sc, op, frames = recording
    frames = list(frames)
    frames[BAD] = _garble(frames[BAD], kind, np.random.default_rng(1))
    res, e = track_synthetic(sc, op, frames, skip=[BAD])
    warn = [w for w in res.summary["warnings"] if "corrupt" in w]
    assert len(warn) == 1 and f"frame {BAD}" in warn[0], res.summary["warnings"]
    assert BAD not in set(res.centerline.frame)
    assert set(res.centerline.frame) == set(range(len(frames))) - {BAD}
    assert res.summary["corrupt_frames"] == [BAD]
    for key, limit in TARGETS.items():
        assert abs(e[key]) < limit, f"{key} = {e[key]:.3g} (target {limit})"
    assert e["contact_missing"] == 0 and e["final_state_ok"]


@pytest.mark.parametrize("kind", ["noise", "band", "tiles"])
def test_corrupt_first_frame_is_skipped(recording, kind):
    """The background and the strip at rest come from the first usable frame: a garbled one is passed over."""
    sc, op, frames = recording
    frames = list(frames)
    frames[0] = _garble(frames[0], kind, np.random.default_rng(3))
    res, e = track_synthetic(sc, op, frames, skip=[0])
    warn = [w for w in res.summary["warnings"] if "corrupt" in w]
    assert len(warn) == 1 and "frame 0," in warn[0], res.summary["warnings"]
    assert set(res.centerline.frame) == set(range(1, len(frames)))
    for key, limit in TARGETS.items():
        assert abs(e[key]) < limit, f"{key} = {e[key]:.3g} (target {limit})"


def test_without_the_check_the_strip_is_lost_after_a_corrupt_frame(recording, monkeypatch):
    """The case above is a real one: tracked as any other frame, the garbled frame throws the strip
    off.  (A band of garbage rows no longer does: the loop it drew into the chain is cut, see
    pipeline.track.strip.doubling_back.  A wholly garbled frame threw it 7 px off; since the
    prediction with the motion's last change and the larger step with a better length are tried
    where a result shows a lost part, 1.0 px, still over the target.)"""
    sc, op, frames = recording
    frames = list(frames)
    frames[BAD] = _garble(frames[BAD], "noise", np.random.default_rng(1))
    monkeypatch.setattr("pipeline.track.tracker.CORRUPT_FRACTION", 1.0)
    _, e = track_synthetic(sc, op, frames, skip=[BAD])
    assert e["centerline_worst_rms_px"] > TARGETS["centerline_worst_rms_px"]


def test_two_corrupt_frames_in_a_row(recording):
    sc, op, frames = recording
    frames = list(frames)
    rng = np.random.default_rng(2)
    for k in (BAD, BAD + 1):
        frames[k] = _garble(frames[k], "noise", rng)
    res, e = track_synthetic(sc, op, frames, skip=[BAD, BAD + 1])
    warn = [w for w in res.summary["warnings"] if "corrupt" in w]
    assert len(warn) == 1 and warn[0].startswith("2 corrupt frame(s)"), warn
    assert e["centerline_worst_rms_px"] < TARGETS["centerline_worst_rms_px"]
    assert e["contact_rms_px"] < TARGETS["contact_rms_px"]


@pytest.mark.parametrize("condition,preset", [("backlit", "fold-closing"), ("R 25 px", "fold-encapsulated"),
                                              ("reflective support", "fold-closing")])
def test_fast_arms_and_drops_are_not_taken_for_corruption(condition, preset):
    """Closing arms sweep by 12 px a frame, a wrapping strip and a small drop change fast: every frame kept."""
    sc, op = grid_point(condition, preset)
    frames = list(render_frames(sc, op, seed=3))
    res, _ = track_synthetic(sc, op, frames)
    assert not [w for w in res.summary["warnings"] if "corrupt" in w] and res.summary["corrupt_frames"] == []
    assert res.summary["strip_rest_found_as"] == "dark line"
    assert set(res.centerline.frame) == set(range(len(frames)))


def _disc(shape, x, y, r):
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    return np.clip(r + 0.5 - np.hypot(xx - x, yy - y), 0, 1).astype(np.float32)


def _scene(t, rng, shape=(200, 300)):
    """A drop falling 12 px a frame, a thin bar (4 px) sweeping 14 px a frame (the reach 16 px), noise 0.02."""
    f = 0.9 * _disc(shape, 150, 40 + 12 * t, 25)
    f[:, 60 + 14 * t:64 + 14 * t] = 0.8
    return (f + rng.normal(0, 0.02, shape)).astype(np.float32)


def test_departure_ignores_motion_and_counts_glitches():
    rng = np.random.default_rng(0)
    a, f = _scene(0, rng), _scene(1, rng)
    assert departure(LocalRange.of(a), f, 0.4) < 1e-3
    assert departure(LocalRange.of(f), a, 0.4) < 1e-3       # either way round
    g = f.copy()
    g[50:90, 200:280] = 0.7                                  # 40 x 80 px of garbage: 5.3 % of the frame
    frac = departure(LocalRange.of(a), g, 0.4)
    assert 0.8 * (40 * 80) / g.size < frac <= 1.05 * (40 * 80) / g.size
    assert frac > image.CORRUPT_FRACTION


def _kept(frames):
    """Run the frame filter on feature maps standing for raw frames: (frames kept, frames found corrupt)."""
    n = len(frames)
    usable, saturated, corrupt = np.zeros(n, bool), np.zeros(n), []
    out = list(_feature_frames(iter(frames[1:]), 0, frames[0], lambda im: im, 1.0, usable, saturated, 0.4,
                               corrupt))
    return [i for i, _ in out], sorted(i for i, _ in corrupt)


@pytest.mark.parametrize("bad", [[5], [5, 6], [5, 6, 7], [11]])
def test_runs_of_corrupt_frames_and_the_last_frame(bad):
    rng = np.random.default_rng(1)
    frames = [_scene(t, rng) for t in range(12)]
    for k in bad:
        frames[k] = rng.uniform(-0.2, 1.2, frames[k].shape).astype(np.float32)
    kept, corrupt = _kept(frames)
    assert corrupt == bad
    assert kept == [i for i in range(12) if i not in bad]     # in order, each once


def test_a_lasting_change_is_not_corruption():
    """Something new that stays (the lamp, a splash settling) is kept, as is a run longer than looked for."""
    rng = np.random.default_rng(2)
    frames = [_scene(t, rng) for t in range(12)]
    for k in range(5, 12):
        frames[k][120:180, 180:280] += 0.6                   # 10 % of the frame changes from frame 5 on
    kept, corrupt = _kept(frames)
    assert corrupt == [] and kept == list(range(12))
    frames = [_scene(t, rng) for t in range(12)]
    for k in range(5, 5 + CORRUPT_RUN_MAX + 1):              # garbage longer than the run looked for: kept
        frames[k] = rng.uniform(-0.2, 1.2, frames[k].shape).astype(np.float32)
    kept, corrupt = _kept(frames)
    assert corrupt == [] and kept == list(range(12))
