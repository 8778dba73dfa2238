"""Bad input to pipeline.io: every case a PipelineError naming the file and the problem."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.errors import InputError, ParameterError, PipelineError
from pipeline.io import open_recording, write_recording


def frames(n=10, shape=(24, 32), bit_depth=8, seed=0):
    rng = np.random.default_rng(seed)
    dtype = np.uint8 if bit_depth == 8 else np.uint16
    return [rng.integers(0, 2 ** bit_depth, shape, dtype=dtype) for _ in range(n)]


def one_line(exc: PipelineError, path) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError) as exc:
        open_recording(tmp_path / "nope.avi")
    assert "no such file" in one_line(exc, tmp_path / "nope.avi")


def test_unknown_extension_lists_supported(tmp_path):
    p = tmp_path / "drop.xyz"
    p.write_bytes(b"not a video at all")
    with pytest.raises(InputError) as exc:
        open_recording(p)
    msg = one_line(exc, p)
    for ext in (".avi", ".mp4", ".tif", ".mraw", ".cine", "folder"):
        assert ext in msg


def test_unknown_extension_sniffed_by_content(tmp_path):
    src = write_recording(tmp_path / "a.cine", frames(3), fps=100)
    dst = tmp_path / "a.dat"
    os.rename(src, dst)
    with open_recording(dst) as rec:
        assert len(rec) == 3


@pytest.mark.parametrize("name,data,reason", [
    ("e.avi", b"", "empty"),
    ("g.avi", b"RIFF" + bytes(range(256)) * 8, "cannot be opened as a video"),
    ("g.mp4", b"\x00\x00\x00\x18ftypmp42" + bytes(500), "moov"),
    ("g.tif", b"II*\x00" + bytes(range(200)), "TIFF"),
    ("g.cine", b"XY" + bytes(200), "not a CINE file"),
    ("h.cine", b"CI" + bytes(60), "too short"),
    ("i.cine", b"CI" + bytes(22) + b"\xff" * 200, "past the end"),
])
def test_corrupt_files(tmp_path, name, data, reason):
    p = tmp_path / name
    p.write_bytes(data)
    with pytest.raises(InputError) as exc:
        open_recording(p)
    assert reason in one_line(exc, p)


def truncate(path, fraction):
    size = os.path.getsize(path)
    with open(path, "r+b") as fh:
        fh.truncate(int(size * fraction))


@pytest.mark.parametrize("name", ["t.mraw", "t.cine", "t.tif", "t.avi"])
def test_truncated_recording_keeps_readable_frames(tmp_path, name):
    data = frames(20, (48, 64), seed=5)
    path = write_recording(tmp_path / name, data, fps=500)
    truncate(path, 0.6)
    with open_recording(path) as rec:
        n = len(rec)
        assert 5 <= n < 20 and rec.n_readable == n
        # a cut TIFF loses the rest of its page chain: only a lower bound is known
        assert rec.n_declared == 20 if name != "t.tif" else n < rec.n_declared <= 20
        assert any("truncated" in w and str(n) in w for w in rec.warnings)
        for k in range(n):
            np.testing.assert_array_equal(rec.get_frame(k), data[k])
        with pytest.raises(InputError) as exc:
            rec.get_frame(n)
        assert "declares" in one_line(exc, path)


def test_truncated_mp4_is_a_clear_error(tmp_path):
    path = write_recording(tmp_path / "t.mp4", frames(30, (48, 64)), fps=500)
    truncate(path, 0.5)
    with pytest.raises(InputError) as exc:
        open_recording(path)
    assert "moov" in one_line(exc, path)


def test_mraw_without_header_or_data(tmp_path):
    path = write_recording(tmp_path / "m.mraw", frames(3), fps=100)
    header = path.with_suffix(".cihx")
    os.rename(header, tmp_path / "other.cihx")
    with pytest.raises(InputError) as exc:
        open_recording(path)
    assert "m.cihx" in one_line(exc, path)
    os.rename(tmp_path / "other.cihx", header)
    os.remove(path)
    with pytest.raises(InputError) as exc:
        open_recording(header)
    assert "m.mraw is missing" in one_line(exc, header)
    with pytest.raises(InputError) as exc:
        open_recording(path)
    assert "header is there" in one_line(exc, path)


def test_mraw_corrupt_header(tmp_path):
    path = write_recording(tmp_path / "m.mraw", frames(3), fps=100)
    path.with_suffix(".cihx").write_text("<cih><frameInfo>broken")
    with pytest.raises(InputError) as exc:
        open_recording(path)
    assert "header" in one_line(exc, path.with_suffix(".cihx"))


def test_mraw_shorter_than_one_frame(tmp_path):
    path = write_recording(tmp_path / "m.mraw", frames(3, (24, 32), 12), fps=100, bit_depth=12)
    truncate(path, 0.2)
    with pytest.raises(InputError) as exc:
        open_recording(path)
    assert "declares 3 frames but none" in one_line(exc, path)


def test_folder_errors(tmp_path):
    import cv2
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError) as exc:
        open_recording(empty)
    assert "no frame images" in one_line(exc, empty)

    mixed = tmp_path / "mixed"
    mixed.mkdir()
    cv2.imwrite(str(mixed / "a1.png"), np.zeros((4, 4), np.uint8))
    cv2.imwrite(str(mixed / "a2.bmp"), np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError) as exc:
        open_recording(mixed)
    assert "mixes image types" in one_line(exc, mixed)

    bad = tmp_path / "bad"
    bad.mkdir()
    cv2.imwrite(str(bad / "f1.png"), np.zeros((4, 4), np.uint8))
    (bad / "f2.png").write_bytes(b"\x89PNG garbage")
    cv2.imwrite(str(bad / "f3.png"), np.zeros((5, 4), np.uint8))
    with open_recording(bad) as rec:
        assert len(rec) == 3
        with pytest.raises(InputError) as exc:
            rec.get_frame(1)
        assert "f2.png" in one_line(exc, bad) and "not a readable image" in str(exc.value)
        with pytest.raises(InputError) as exc:
            rec.get_frame(2)
        assert "f3.png" in str(exc.value) and "5x4" in str(exc.value)

    zero = tmp_path / "zero"
    zero.mkdir()
    (zero / "f1.png").write_bytes(b"")
    with pytest.raises(InputError) as exc:
        open_recording(zero)
    assert "empty" in one_line(exc, zero)


def test_index_errors(tmp_path):
    path = write_recording(tmp_path / "a.tif", frames(3), fps=100)
    with open_recording(path) as rec:
        for bad in (3, -4):
            with pytest.raises(InputError):
                rec.get_frame(bad)
        with pytest.raises(InputError):
            list(rec.iter_frames(2, 5))
    with pytest.raises(InputError) as exc:
        rec.get_frame(0)
    assert "closed" in str(exc.value)


def test_folder_has_no_fps(tmp_path):
    path = write_recording(str(tmp_path / "f") + "/", frames(2), fps=100)
    with open_recording(path) as rec:
        assert rec.frame_rate is None


@pytest.mark.parametrize("name,kwargs,fragment", [
    ("a.avi", dict(fps=0), "fps must be positive"),
    ("a.avi", dict(fps="fast"), "fps must be a number"),
    ("a.avi", dict(fps=100, bit_depth=12), "8 bit only"),
    ("a.tif", dict(fps=100, bit_depth=9), "bit_depth must be"),
    ("a.xyz", dict(fps=100), "cannot write"),
    ("a.avi", dict(fps=100, colour=True), "colour"),
    ("a.cine", dict(fps=99.5), "whole number"),
    ("b", dict(fps=100, fmt="bmp", bit_depth=16), "8 bit only"),
    ("a.mraw", dict(fps=100, bit_depth=10), "8, 12 or 16"),
])
def test_writer_parameter_errors(tmp_path, name, kwargs, fragment):
    with pytest.raises(ParameterError) as exc:
        write_recording(tmp_path / name, frames(2), **kwargs)
    assert fragment in str(exc.value)
    assert not (tmp_path / name).exists()


def test_writer_frame_errors_leave_nothing(tmp_path):
    cases = [
        ([], "no frames"),
        ([np.zeros((4, 4, 3), np.uint8)], "2-D"),
        ([np.zeros((4, 4), np.uint8), np.zeros((4, 5), np.uint8)], "one shape"),
        ([np.full((4, 4), 300)], "outside the 8-bit range"),
        ([np.full((4, 4), np.nan)], "NaN"),
    ]
    for k, (data, fragment) in enumerate(cases):
        for name in (f"c{k}.tif", f"c{k}.mraw", f"c{k}.cine", f"c{k}.avi", f"d{k}/"):
            target = str(tmp_path) + "/" + name
            with pytest.raises(ParameterError) as exc:
                write_recording(target, data, fps=100)
            assert fragment in str(exc.value)
    left = [p.name for p in tmp_path.iterdir()]
    assert left == []


def test_mislabelled_file_is_read_by_content_and_failures_list_each_reader(tmp_path):
    src = write_recording(tmp_path / "a.tif", frames(3), fps=100)
    wrong = tmp_path / "a.avi"
    os.rename(src, wrong)
    with open_recording(wrong) as rec:          # OpenCV fails, the TIFF signature is recognised
        assert len(rec) == 3 and rec.frame_rate == 100
    bad = tmp_path / "b.avi"
    bad.write_bytes(b"II*\x00" + bytes(range(100)))
    with pytest.raises(InputError) as exc:
        open_recording(bad)
    msg = one_line(exc, bad)
    assert "OpenCV video reader:" in msg and "tifffile TIFF reader:" in msg


def test_header_announcing_zero_frames(tmp_path):
    from pipeline.io.mraw import _cihx_text
    raw = tmp_path / "z.mraw"
    raw.write_bytes(bytes(100))
    (tmp_path / "z.cihx").write_text(_cihx_text(4, 4, 0, 1000, 8, 8))
    with pytest.raises(InputError) as exc:
        open_recording(raw)
    assert "holds no frames" in one_line(exc, raw)
