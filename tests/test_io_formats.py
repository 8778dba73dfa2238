"""Round trips through every writer and reader of pipeline.io."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.io import Recording, open_recording, write_recording


def noise_frames(n, shape, bit_depth, seed=0):
    rng = np.random.default_rng(seed)
    dtype = np.uint8 if bit_depth == 8 else np.uint16
    return [rng.integers(0, 2 ** bit_depth, shape, dtype=dtype) for _ in range(n)]


def smooth_frames(n, shape, seed=0):
    """A drifting smooth pattern, each frame different (for lossy codecs)."""
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    return [(128 + 90 * np.sin(xx / 9.0 + 0.4 * k) * np.cos(yy / 13.0 - 0.1 * k)).astype(np.uint8)
            for k in range(n)]


LOSSLESS = [
    ("v.avi", 8, {}),
    ("r.avi", 8, {"codec": "raw"}),
    ("s.tif", 8, {}),
    ("s16.tif", 16, {}),
    ("s12.tiff", 12, {"compression": "zlib"}),
    ("png/", 8, {}),
    ("png16", 16, {"fmt": "png"}),
    ("bmp", 8, {"fmt": "bmp"}),
    ("tif", 16, {"fmt": "tiff"}),
    ("m8.mraw", 8, {}),
    ("m12.mraw", 12, {}),
    ("m12u.mraw", 12, {"packed": False}),
    ("m16.mraw", 16, {}),
    ("c8.cine", 8, {}),
    ("c12.cine", 12, {}),
    ("c10p.cine", 10, {"packed": True}),
    ("c12p.cine", 12, {"packed": True}),
]
HAS_FPS = {".avi", ".tif", ".tiff", ".mraw", ".cine"}


@pytest.mark.parametrize("name,bit_depth,options", LOSSLESS, ids=[c[0] for c in LOSSLESS])
def test_lossless_round_trip(tmp_path, name, bit_depth, options):
    frames = noise_frames(7, (24, 40), bit_depth, seed=len(name))
    target = str(tmp_path / name) + ("/" if name.endswith("/") else "")
    path = write_recording(target, iter(frames), fps=2500, bit_depth=bit_depth, **options)
    with open_recording(path) as rec:
        assert isinstance(rec, Recording)
        assert len(rec) == 7 and rec.n_declared == 7 and rec.warnings == []
        assert rec.frame_shape == (24, 40)
        expected_depth = bit_depth if not (options.get("fmt") and bit_depth > 8) else 16
        assert rec.bit_depth == expected_depth
        if path.suffix.lower() in HAS_FPS:
            assert rec.frame_rate == pytest.approx(2500)
        else:
            assert rec.frame_rate is None
        seq = list(rec.iter_frames())
        for k in (3, 0, 6, 1, -1):  # random access, negative index too
            got = rec.get_frame(k)
            assert got.shape == (24, 40) and got.dtype == frames[k].dtype
            np.testing.assert_array_equal(got, frames[k])
        for got, want in zip(seq, frames):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(list(rec.iter_frames(2, 4))[1], frames[3])
        # frames are the caller's: modifying one in place changes nothing read later
        for k in (0, 6):
            rec.get_frame(k)[:] = 1
            np.testing.assert_array_equal(rec.get_frame(k), frames[k])


@pytest.mark.parametrize("name,options,tol_mean,tol_max",
                         [("v.mp4", {"crf": 17, "gop": 6}, 1.5, 20), ("v.mov", {"quality": 8}, 2.5, 30),
                          ("j.avi", {"codec": "mjpg", "quality": 95}, 1.5, 20)])
def test_lossy_round_trip_and_exact_random_access(tmp_path, name, options, tol_mean, tol_max):
    frames = smooth_frames(40, (64, 96))
    path = write_recording(tmp_path / name, frames, fps=10000, **options)
    with open_recording(path) as rec:
        assert len(rec) == 40 and rec.frame_shape == (64, 96) and rec.bit_depth == 8
        assert rec.frame_rate == pytest.approx(10000)
        seq = list(rec.iter_frames())
        errs = [np.abs(a.astype(int) - b.astype(int)) for a, b in zip(seq, frames)]
        assert max(e.mean() for e in errs) < tol_mean
        assert max(e.max() for e in errs) < tol_max
        # random access must give exactly the frame a sequential decode gives
        order = [37, 5, 22, 21, 39, 0, 13, 30, 2, 38]
        for k in order:
            np.testing.assert_array_equal(rec.get_frame(k), seq[k])
        # and neighbouring frames are told apart (the pattern drifts each frame)
        assert np.abs(rec.get_frame(21).astype(int) - seq[22]).mean() > 5 * tol_mean
    with open_recording(path, seek="never") as rec:
        for k in order[:4]:
            np.testing.assert_array_equal(rec.get_frame(k), seq[k])


def test_avi_high_frame_rate_and_odd_size(tmp_path):
    frames = noise_frames(3, (33, 47), 8)
    for fps in (29.97, 30000, 123456):
        path = write_recording(tmp_path / f"r{int(fps)}.avi", frames, fps=fps)
        with open_recording(path) as rec:
            assert rec.frame_rate == pytest.approx(fps, rel=1e-6)
            np.testing.assert_array_equal(rec.get_frame(2), frames[2])


def test_colour_input_is_converted_to_grey(tmp_path):
    import cv2
    folder = tmp_path / "colour"
    folder.mkdir()
    rng = np.random.default_rng(3)
    imgs = [rng.integers(0, 256, (10, 12, 3), dtype=np.uint8) for _ in range(2)]
    for k, img in enumerate(imgs):
        cv2.imwrite(str(folder / f"f{k}.png"), img)
    with open_recording(folder) as rec:
        got = rec.get_frame(1)
        assert got.shape == (10, 12) and got.dtype == np.uint8
        b, g, r = (imgs[1][..., c].astype(float) for c in range(3))
        np.testing.assert_allclose(got, 0.114 * b + 0.587 * g + 0.299 * r, atol=1.0)


def test_folder_natural_order(tmp_path):
    import cv2
    folder = tmp_path / "nat"
    folder.mkdir()
    for k in (1, 2, 10, 11, 100):
        cv2.imwrite(str(folder / f"frame{k}.png"), np.full((4, 4), k, np.uint8))
    (folder / "notes.txt").write_text("lab notes")
    with open_recording(folder) as rec:
        assert [int(f[0, 0]) for f in rec.iter_frames()] == [1, 2, 10, 11, 100]
        assert any("notes.txt" in w for w in rec.warnings)


def test_single_frame_recordings(tmp_path):
    frame = noise_frames(1, (16, 16), 12)
    for name in ("one.tif", "one.mraw", "one.cine", "one/"):
        target = str(tmp_path / name) + ("/" if name.endswith("/") else "")
        path = write_recording(target, frame, fps=1000, bit_depth=12)
        with open_recording(path) as rec:
            assert len(rec) == 1
            np.testing.assert_array_equal(rec.get_frame(0), frame[0])
    path = write_recording(tmp_path / "one.avi", noise_frames(1, (16, 16), 8), fps=1000)
    with open_recording(path) as rec:
        assert len(rec) == 1 and rec.get_frame(0).shape == (16, 16)


def test_mraw_written_files_are_readable_by_pymraw(tmp_path):
    import warnings
    import pyMRAW
    for bd, opts in ((8, {}), (12, {}), (16, {}), (12, {"packed": False})):
        frames = noise_frames(4, (12, 20), bd, seed=bd)
        path = write_recording(tmp_path / f"p{bd}{len(opts)}.mraw", frames, fps=7500, bit_depth=bd, **opts)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            images, cih = pyMRAW.load_video(str(path.with_suffix(".cihx")))
        assert cih["Record Rate(fps)"] == 7500 and cih["Total Frame"] == 4
        np.testing.assert_array_equal(np.asarray(images), np.stack(frames))


def test_cine_written_files_are_readable_by_pims(tmp_path):
    import pims
    for bd, opts in ((8, {}), (12, {}), (12, {"packed": True}), (10, {"packed": True})):
        frames = noise_frames(3, (12, 20), bd, seed=bd)
        path = write_recording(tmp_path / f"p{bd}{len(opts)}.cine", frames, fps=9000, bit_depth=bd, **opts)
        c = pims.Cine(str(path))
        try:
            assert len(c) == 3 and c.frame_rate == 9000
            for k in range(3):
                np.testing.assert_array_equal(np.asarray(c.get_frame(k)), frames[k])
        finally:
            c.close()


def test_writer_streams_a_generator_and_accepts_floats(tmp_path):
    gen = (np.full((8, 8), k + 0.4) for k in range(5))
    path = write_recording(tmp_path / "g.tif", gen, fps=100, bit_depth=12)
    with open_recording(path) as rec:
        assert [int(rec.get_frame(k)[0, 0]) for k in range(5)] == [0, 1, 2, 3, 4]
    path = write_recording(tmp_path / "c.tif", [np.full((4, 4), 300.0)], fps=100, clip=True)
    with open_recording(path) as rec:
        assert rec.get_frame(0).max() == 255


def test_inexact_seeking_is_detected_and_avoided(tmp_path, monkeypatch):
    """A decoder whose seeks land one frame late must not return wrong frames."""
    from pipeline.io import video

    class LateSeek:
        def __init__(self, cap):
            self._cap = cap

        def set(self, prop, value):
            if prop == video_cv2.CAP_PROP_POS_FRAMES:
                value += 1
            return self._cap.set(prop, value)

        def __getattr__(self, name):
            return getattr(self._cap, name)

    import cv2 as video_cv2
    original = video.VideoRecording._open_capture

    def open_late(self):
        original(self)
        self._cap = LateSeek(self._cap)

    monkeypatch.setattr(video.VideoRecording, "_open_capture", open_late)
    frames = smooth_frames(30, (32, 48))
    path = write_recording(tmp_path / "late.mp4", frames, fps=1000, gop=5)
    with open_recording(path, seek="never") as ref:
        seq = list(ref.iter_frames())
    with open_recording(path) as rec:
        assert len(rec) == 30
        for k in (25, 3, 29, 10, 0, 17):
            np.testing.assert_array_equal(rec.get_frame(k), seq[k])
        assert any("seeking" in w and "inexact" in w for w in rec.warnings)


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_two_gigabyte_mraw_is_memory_mapped_not_loaded(tmp_path):
    """A 2.1 GB 12-bit MRAW (sparse file) opens and reads frames using ~ one frame of memory."""
    from pipeline.io.mraw import _cihx_text
    h, w, n = 1024, 1024, 1400
    raw = tmp_path / "big.mraw"
    with open(raw, "wb") as fh:
        fh.truncate(h * w * 3 // 2 * n)           # sparse: no disk, reads as zeros
        # one recognisable frame near the end: pixels 0x123, 0x456 repeated
        fh.seek(h * w * 3 // 2 * (n - 2))
        fh.write(bytes([0x12, 0x34, 0x56]) * (h * w // 2))
    (tmp_path / "big.cihx").write_text(_cihx_text(h, w, n, 5000, 12, 12))
    before = _rss_bytes()
    with open_recording(raw) as rec:
        assert len(rec) == n and rec.frame_shape == (h, w) and rec.bit_depth == 12
        f = rec.get_frame(n - 2)
        assert f[0, 0] == 0x123 and f[0, 1] == 0x456 and f[-1, -1] == 0x456
        assert rec.get_frame(n - 1).max() == 0 and rec.get_frame(7).max() == 0
    assert _rss_bytes() - before < 200e6


def test_pymraw_written_cih_text_header_is_read(tmp_path):
    import pyMRAW
    frames = np.stack(noise_frames(3, (16, 24), 12, seed=9))
    mraw, cih = pyMRAW.save_mraw(frames, str(tmp_path / "py.cih"), bit_depth=16,
                                 info_dict={"Record Rate(fps)": 4000})
    with open_recording(mraw) as rec:
        assert len(rec) == 3 and rec.frame_shape == (16, 24) and rec.frame_rate == 4000
        assert rec.bit_depth == 12            # pyMRAW writes an effective depth of 12 in 16-bit words
        np.testing.assert_array_equal(np.stack(list(rec.iter_frames())), frames)
    with open_recording(cih) as rec:
        assert len(rec) == 3


def test_imagej_and_colour_tiff(tmp_path):
    import tifffile
    stack = np.stack(noise_frames(4, (10, 14), 16, seed=2))
    tifffile.imwrite(tmp_path / "ij.tif", stack, imagej=True, metadata={"finterval": 0.0005, "axes": "TYX"})
    with open_recording(tmp_path / "ij.tif") as rec:
        assert len(rec) == 4 and rec.frame_rate == pytest.approx(2000) and rec.bit_depth == 16
        np.testing.assert_array_equal(rec.get_frame(3), stack[3])
    rgb = np.random.default_rng(4).integers(0, 256, (2, 10, 14, 3), dtype=np.uint8)
    tifffile.imwrite(tmp_path / "rgb.tif", rgb, photometric="rgb")
    with open_recording(tmp_path / "rgb.tif") as rec:
        assert len(rec) == 2 and rec.frame_shape == (10, 14) and rec.frame_rate is None
        r, g, b = (rgb[1][..., c].astype(float) for c in range(3))
        np.testing.assert_allclose(rec.get_frame(1), 0.299 * r + 0.587 * g + 0.114 * b, atol=1.0)


def test_colour_video_is_converted_to_grey(tmp_path):
    import imageio_ffmpeg
    rng = np.random.default_rng(6)
    rgb = [rng.integers(0, 256, (16, 24, 3), dtype=np.uint8) for _ in range(3)]
    path = tmp_path / "colour.avi"
    gen = imageio_ffmpeg.write_frames(str(path), (24, 16), fps=50, codec="ffv1", pix_fmt_in="rgb24",
                                      pix_fmt_out="bgr0", macro_block_size=1, quality=None,
                                      ffmpeg_log_level="error")
    gen.send(None)
    for f in rgb:
        gen.send(f)
    gen.close()
    with open_recording(path) as rec:
        assert len(rec) == 3 and rec.frame_shape == (16, 24) and rec.bit_depth == 8
        for k in (2, 0):
            r, g, b = (rgb[k][..., c].astype(float) for c in range(3))
            np.testing.assert_allclose(rec.get_frame(k), 0.299 * r + 0.587 * g + 0.114 * b, atol=1.0)


def test_mraw_16bit_effective_bits_on_the_higher_side(tmp_path):
    frames = noise_frames(2, (6, 10), 12, seed=8)
    path = write_recording(tmp_path / "hi.mraw", [f << 4 for f in frames], fps=100, bit_depth=16)
    header = path.with_suffix(".cihx")
    text = header.read_text().replace("<depth>16</depth><side>Lower</side>", "<depth>12</depth><side>Higher</side>")
    header.write_text(text)
    with open_recording(path) as rec:
        assert rec.bit_depth == 12
        np.testing.assert_array_equal(rec.get_frame(1), frames[1])
