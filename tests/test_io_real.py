"""pipeline.io readers on real camera files (../shared/data/real, read in place)."""

from __future__ import annotations

import warnings

import numpy as np

from pipeline.io import load_metadata, open_recording


def test_photron_ball_12bit_header(real_data):
    with open_recording(real_data / "ball_12bit.mraw") as rec:
        assert len(rec) == 15 and rec.n_declared == 15
        assert rec.frame_shape == (384, 384)
        assert rec.frame_rate == 30000
        assert rec.bit_depth == 12
        assert rec.warnings == []
    # the header path opens the same recording
    with open_recording(real_data / "ball_12bit.cihx") as rec:
        assert len(rec) == 15 and rec.frame_rate == 30000


def _dark_disc(frame):
    """Centroid (row, col), equivalent radius and centre value of the dark disc above the surface."""
    top = frame[:300].astype(float)
    background = np.median(top)
    mask = top < 0.3 * background
    rows, cols = np.nonzero(mask)
    return rows.mean(), cols.mean(), np.sqrt(mask.sum() / np.pi), top, background


def test_photron_ball_pixels(real_data):
    with open_recording(real_data / "ball_12bit.mraw") as rec:
        frames = np.stack(list(rec.iter_frames()))
        assert frames.dtype == np.uint16
        assert frames.max() <= 4095           # 12-bit values, not shifted into 16 bit
        assert frames.max() > 2048            # ... and not scaled down either
        np.testing.assert_array_equal(rec.get_frame(9), frames[9])
    centres = []
    for f in frames:
        r, c, radius, top, background = _dark_disc(f)
        assert background > 3500               # bright backlight (saturating)
        assert 50 < radius < 75                # the ball is a disc ~ 128 px across
        # a backlit sphere acts as a lens: its centre is bright inside the dark disc
        centre = top[int(r) - 5:int(r) + 6, int(c) - 5:int(c) + 6].mean()
        ring = top[int(r) - int(0.8 * radius), int(c)]
        assert centre > 0.5 * background and ring < 0.3 * background
        centres.append(r)
    # consecutive frames differ: the ball falls, down the image, monotonically
    assert all(np.any(a != b) for a, b in zip(frames[:-1], frames[1:]))
    assert np.all(np.diff(centres) > 0)
    assert 10 < centres[-1] - centres[0] < 60


def test_photron_ball_matches_pymraw(real_data):
    import pyMRAW
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        images, _ = pyMRAW.load_video(str(real_data / "ball_12bit.cihx"))
    with open_recording(real_data / "ball_12bit.mraw") as rec:
        for k in (0, 7, 14):
            np.testing.assert_array_equal(rec.get_frame(k), images[k])


def test_photron_beam_16bit_container(real_data):
    with open_recording(real_data / "beam.mraw") as rec:
        assert len(rec) == 4 and rec.frame_shape == (80, 1024)
        assert rec.frame_rate == 50000 and rec.bit_depth == 12
        frames = np.stack(list(rec.iter_frames()))
    assert frames.max() <= 4095
    # speckle: high local contrast along the beam
    assert frames[0].std() > 200
    assert np.any(frames[0] != frames[3])


def test_phantom_cine(real_data):
    import pims
    with open_recording(real_data / "cine_781.cine") as rec:
        assert len(rec) == 15 and rec.frame_shape == (256, 256)
        assert rec.frame_rate == 90000 and rec.bit_depth == 12
        frames = np.stack(list(rec.iter_frames()))
        assert frames.dtype == np.uint16 and frames.max() <= 4095
        ref = pims.Cine(str(real_data / "cine_781.cine"))
        try:
            for k in (0, 6, 14):
                np.testing.assert_array_equal(rec.get_frame(k), np.asarray(ref.get_frame(k)))
        finally:
            ref.close()
    # bright background, a dark fibre entering from the bottom edge
    assert np.median(frames[0]) > 2000
    bottom_row = frames[0][-1].astype(float)
    assert bottom_row.min() < 0.5 * np.median(bottom_row)
    assert all(np.any(a != b) for a, b in zip(frames[:-1], frames[1:]))


def test_real_file_fps_reaches_metadata(real_data):
    meta = load_metadata(real_data / "ball_12bit.mraw", overrides={"strip_length_mm": 20})
    assert meta.fps == 30000 and meta.fps_source == "file" and meta.warnings == ()
    meta = load_metadata(real_data / "cine_781.cine", overrides={"strip_length_mm": 20, "fps": 1000})
    assert meta.fps == 1000 and meta.fps_source == "override"
    assert any("90000" in w for w in meta.warnings)
