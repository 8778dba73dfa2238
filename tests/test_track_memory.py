"""track_recording streams the frames: same results as in memory, memory far below the recording's size."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pandas as pd
import pytest

from pipeline.io import open_recording, write_recording
from pipeline.synth import Optics, Scenario, render_frames
from pipeline.track import track_frames, track_recording

SC = Scenario(n_frames=45, fold="open", fold_start_s=0.5e-3, fold_duration_s=2.5e-3)
OP = Optics()


@pytest.fixture(scope="module")
def frames():
    return list(render_frames(SC, OP, seed=3))


def _same(a, b):
    assert a.summary.keys() == b.summary.keys()
    for k in a.summary:
        if k in ("source",):
            continue
        va, vb = a.summary[k], b.summary[k]
        if isinstance(va, float) and np.isnan(va):
            assert np.isnan(vb), k
        else:
            assert va == vb, k
    pd.testing.assert_frame_equal(a.frames, b.frames, check_exact=True)
    pd.testing.assert_frame_equal(a.centerline, b.centerline, check_exact=True)


def test_streamed_recording_equals_frames_in_memory(frames, tmp_path):
    """A recording tracked from disk gives exactly what the same frames give in memory (blank frame included)."""
    fr = [f.copy() for f in frames]
    fr[20] = np.zeros_like(fr[20])            # a blank frame mid-recording: skipped, warned, same in both
    video = write_recording(tmp_path / "rec.mraw", fr, SC.fps, bit_depth=8)
    meta = {"fps": SC.fps, "mm_per_px": SC.mm_per_px, "strip_length_mm": SC.strip_length_mm}
    streamed = track_recording(video, meta=meta)
    with open_recording(video) as rec:
        in_memory = [rec.get_frame(i) for i in range(len(rec))]
    ref = track_frames(in_memory, fps=SC.fps, strip_length_mm=SC.strip_length_mm, mm_per_px=SC.mm_per_px,
                       full_scale=255.0)
    _same(streamed, ref)
    assert any("blank or unusable" in w for w in streamed.summary["warnings"])


def test_peak_memory_far_below_recording_size(frames, tmp_path):
    """A 600-frame recording (79 MB) is tracked with a traced peak under 25 % of its size.

    The drop settles after the rendered frames; the recording goes on with
    the last frame repeated (a still scene), so the tracker follows every
    frame.  Holding the frames in a list (the old reader) alone takes 100 %.
    """
    n = 600
    still = frames[-1]
    video = write_recording(tmp_path / "long.mraw", (frames[k] if k < len(frames) else still for k in range(n)),
                            SC.fps, bit_depth=8)
    size = n * still.nbytes
    meta = {"fps": SC.fps, "mm_per_px": SC.mm_per_px, "strip_length_mm": SC.strip_length_mm}
    tracemalloc.start()
    try:
        res = track_recording(video, meta=meta)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert res.frames.shape[0] == n and (res.frames.phase == "contact").sum() > n - len(frames)
    assert peak < 0.25 * size, f"peak {peak / 1e6:.1f} MB for a {size / 1e6:.1f} MB recording"


def test_unreadable_frame_mid_file_tracks_the_readable_ones(frames, tmp_path):
    """A page that cannot be decoded: the frames before it are tracked (exactly as in memory), with a warning."""
    import tifffile

    video = write_recording(tmp_path / "c.tif", frames, SC.fps, compression="zlib")
    with tifffile.TiffFile(video) as t:
        off, cnt = t.pages[40].dataoffsets[0], t.pages[40].databytecounts[0]
    raw = bytearray(video.read_bytes())
    raw[off:off + cnt] = b"\0" * cnt
    video.write_bytes(bytes(raw))
    meta = {"fps": SC.fps, "mm_per_px": SC.mm_per_px, "strip_length_mm": SC.strip_length_mm}
    res = track_recording(video, meta=meta)
    assert res.summary["n_frames"] == 40
    assert any(w.startswith(f"only 40 of {len(frames)} frames could be read") for w in res.summary["warnings"])
    ref = track_frames(frames[:40], fps=SC.fps, strip_length_mm=SC.strip_length_mm, mm_per_px=SC.mm_per_px,
                       full_scale=255.0)
    pd.testing.assert_frame_equal(res.frames, ref.frames, check_exact=True)
    pd.testing.assert_frame_equal(res.centerline, ref.centerline, check_exact=True)
