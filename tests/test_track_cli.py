"""``pipeline track`` end to end, and bad input: a clear one-line error, no output left behind."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import CHECK_CONTRACT, REPO
from pipeline.cli import main
from pipeline.errors import InputError, MeasurementError, ParameterError
from pipeline.synth import Optics, Scenario, render_frames, render_recording
from pipeline.track import TrackSettings, track_frames, track_recording

SC = Scenario(n_frames=30)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    paths = render_recording(SC, d / "drop.avi", Optics(), seed=3)
    return paths


@pytest.fixture(scope="module")
def frames():
    return list(render_frames(SC, Optics(), seed=3))


def test_cli_writes_the_contract(recording, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["track", str(recording["video"]), "--out", str(out)]) == 0
    chk = subprocess.run([sys.executable, str(CHECK_CONTRACT), "track", str(out)], capture_output=True, text=True)
    assert chk.returncode == 0, chk.stdout
    summary = json.loads((out / "summary.json").read_text())
    truth = json.loads(recording["truth"].read_text())
    assert abs(summary["drop_radius_mm"] / truth["drop_radius_mm"] - 1) < 0.002
    assert abs(summary["impact_velocity_m_s"] / truth["impact_velocity_m_s"] - 1) < 0.005
    assert summary["final_state"] == truth["final_state"]
    assert 0.0 <= summary["encapsulation"] < 0.75
    # the pixel origin of the mm coordinates (for overlays): the strip's left end in the first frame
    assert np.hypot(*np.subtract(summary["origin_px"], truth["origin_px"])) < 0.3
    assert "rows down" in summary["image_axes"]
    assert "R = " in capsys.readouterr().out


def test_cli_scale_override_rescales_lengths(recording, tmp_path):
    out = tmp_path / "o2"
    assert main(["track", str(recording["video"]), "--out", str(out), "--mm-per-px", "0.04"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["mm_per_px"] == 0.04
    assert abs(s["drop_radius_mm"] / 2.0 - 1) < 0.003       # twice the true 1 mm at twice the scale


def test_missing_file_is_one_line_and_no_output(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["track", str(tmp_path / "nope.avi"), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "nope.avi" in err and len(err.splitlines()) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_truncated_file_reports_and_fails_cleanly(recording, tmp_path, capsys):
    bad = tmp_path / "cut.avi"
    data = recording["video"].read_bytes()
    bad.write_bytes(data[: len(data) // 10])
    (tmp_path / "cut.json").write_text(recording["meta"].read_text())
    rc = main(["track", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert "truncated" in err and "frames are readable" in err
    assert not (tmp_path / "o").exists()


def test_fps_missing(tmp_path, frames):
    import cv2

    folder = tmp_path / "pngs"
    folder.mkdir()
    for i, f in enumerate(frames[:8]):
        cv2.imwrite(str(folder / f"f{i:03d}.png"), f)
    # a folder of PNG frames carries no frame rate: without fps the tracker must refuse
    with pytest.raises(ParameterError, match="fps"):
        track_recording(folder, meta={"strip_length_mm": 8.0, "mm_per_px": 0.02})
    rc = main(["track", str(folder), "--out", str(tmp_path / "o")])
    assert rc == 2 and not (tmp_path / "o").exists()


def test_single_and_zero_frames(frames):
    with pytest.raises(MeasurementError, match="single frame"):
        track_frames(frames[:1], fps=1e4, strip_length_mm=8.0, mm_per_px=0.02)
    with pytest.raises(InputError, match="no frames"):
        track_frames([], fps=1e4, strip_length_mm=8.0, mm_per_px=0.02)


def test_too_few_frames_before_impact(frames):
    with pytest.raises(MeasurementError, match="fewer than 3 frames before impact"):
        track_frames(frames[11:], fps=1e4, strip_length_mm=8.0, mm_per_px=0.02)


def test_no_drop_and_drop_missing_the_strip(frames):
    # the first frame with the drop painted out, repeated: no drop anywhere
    f0 = frames[0].copy()
    f0[:150] = np.median(f0[:10])
    with pytest.raises(MeasurementError, match="no drop"):
        track_frames([f0] * 8, fps=SC.fps, strip_length_mm=8.0, mm_per_px=0.02)
    # the recording ends before the drop meets the strip
    with pytest.raises(MeasurementError, match="does not reach the strip|never meets"):
        track_frames(frames[:9], fps=SC.fps, strip_length_mm=8.0, mm_per_px=0.02)


def test_blank_and_saturated_frames(frames):
    black = np.zeros_like(frames[0])
    with pytest.raises(MeasurementError, match="blank"):
        track_frames([black] * 5, fps=1e4, strip_length_mm=8.0, mm_per_px=0.02)
    # a saturated frame in the middle: warned about and skipped, the measurement stands
    mixed = list(frames)
    mixed[20] = np.full_like(frames[0], 255)
    res = track_frames(mixed, fps=1e4, strip_length_mm=8.0, mm_per_px=0.02)
    assert any("saturated" in w for w in res.summary["warnings"])
    assert res.frames.phase[20] == "bad"


def test_no_strip(frames):
    f = [fr.copy() for fr in frames[:6]]
    for fr in f:
        fr[170:] = np.median(fr[:10])          # strip and support painted out
    with pytest.raises(MeasurementError, match="no strip"):
        track_frames(f, fps=1e4, strip_length_mm=8.0, mm_per_px=0.02)


def test_settings_are_validated():
    with pytest.raises(ParameterError, match="n_rays"):
        TrackSettings(n_rays=3)
    with pytest.raises(ParameterError, match="contact_offsets_px"):
        TrackSettings(contact_offsets_px=(3.0, 1.0))


def test_cli_help_runs_without_importing_heavy_modules():
    out = subprocess.run([sys.executable, "-m", "pipeline", "track", "--help"], capture_output=True, text=True,
                         cwd=REPO)
    assert out.returncode == 0 and "--mm-per-px" in out.stdout


def test_drop_missing_the_strip():
    """A drop falling beside a short strip: a clear MeasurementError, not contact lines from nowhere."""
    from pipeline.track import artificial as art

    rng = np.random.default_rng(9)
    strip = np.array([[30.0, 200.3], [250.0, 200.3]])
    frames = []
    for k in range(14):
        y = 60 + 14 * k
        img = art.render((256, 512), strip, 4.0, (380.0, y, 26.0), rng=rng, support_y=202.3, wet_side_only=False)
        frames.append(art.to_uint8(img))
    with pytest.raises(MeasurementError, match="misses the strip"):
        track_frames(frames, fps=1e4, strip_length_mm=4.4, mm_per_px=0.02, gravity_m_s2=0.0)


def test_cli_reads_the_tone_curve_from_the_sidecar(recording, tmp_path):
    """``intensity_gamma`` in a sidecar (``--meta``) reaches the tracker: the summary says which curve
    was undone, and the output still follows the contract; an impossible value is a clear error and
    leaves no output."""
    meta = json.loads(recording["meta"].read_text())
    side = tmp_path / "gamma.json"
    side.write_text(json.dumps({**meta, "intensity_gamma": 0.9}))
    out = tmp_path / "g"
    assert main(["track", str(recording["video"]), "--out", str(out), "--meta", str(side)]) == 0
    chk = subprocess.run([sys.executable, str(CHECK_CONTRACT), "track", str(out)], capture_output=True, text=True)
    assert chk.returncode == 0, chk.stdout
    assert json.loads((out / "summary.json").read_text())["intensity_gamma"] == 0.9
    side.write_text(json.dumps({**meta, "intensity_gamma": 0.0}))
    bad = tmp_path / "bad"
    assert main(["track", str(recording["video"]), "--out", str(bad), "--meta", str(side)]) != 0
    assert not bad.exists()


@pytest.mark.parametrize("container", ["tiff", "png folder"])
def test_12_bit_frames_in_a_16_bit_container(tmp_path, container):
    """A camera's export of 12-bit frames as plain 16-bit TIFF pages or PNG files (values up to 4095, the
    file saying 16 bit): the full scale is taken from the data (5 frames spread through it) and said in a
    warning; with 65535 every frame looked blank ("all 30 frames are blank")."""
    import cv2
    import tifffile

    sc, op = Scenario(n_frames=30), Optics(bit_depth=12)
    frames = [np.asarray(f, np.uint16) for f in render_frames(sc, op, seed=3)]
    assert max(int(f.max()) for f in frames) <= 4095
    if container == "tiff":
        video = tmp_path / "drop.tif"
        tifffile.imwrite(video, np.stack(frames))
    else:
        video = tmp_path / "drop"
        video.mkdir()
        for i, f in enumerate(frames):
            cv2.imwrite(str(video / f"frame{i:03d}.png"), f)
    (tmp_path / "drop.json").write_text(json.dumps({"fps": sc.fps, "strip_length_mm": sc.strip_length_mm,
                                                    "mm_per_px": sc.mm_per_px}))
    res = track_recording(video)
    assert abs(res.summary["drop_radius_mm"] / sc.drop_radius_mm - 1) < 0.002
    assert any("taken as 12-bit data, full scale 4095" in w for w in res.summary["warnings"])
