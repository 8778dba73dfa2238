"""End-to-end tests of ``pipeline synth``: files, names, keys, and agreement with the recording."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.io import load_metadata, open_recording

META_KEYS = {"fps", "mm_per_px", "strip_length_mm", "strip_thickness_mm", "strip_width_mm", "youngs_modulus_pa",
             "strip_density_kg_m3"}
TRUTH_KEYS = {"drop_radius_mm", "impact_velocity_m_s", "impact_time_s", "impact_frame", "spreading_max_mm",
              "impact_position_mm", "final_state", "mm_per_px", "strip_length_mm"}


def test_synth_writes_video_metadata_and_truth(tmp_path, capsys):
    out = tmp_path / "drop07.avi"
    rc = main(["synth", "--out", str(out), "--preset", "fold-open", "--frames", "90", "--radius-mm", "0.9",
               "--velocity", "1.2", "--noise", "0.01", "--seed", "4"])
    assert rc == 0
    printed = capsys.readouterr().out
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {"drop07.avi", "drop07.json", "drop07.truth.json", "drop07.truth_frames.csv",
                     "drop07.truth_centerline.csv"}
    assert "drop07.truth.json" in printed
    meta = json.loads((tmp_path / "drop07.json").read_text())
    assert META_KEYS <= set(meta) and meta["fps"] == 10000.0
    rm = load_metadata(out)                       # the io stage reads the sidecar back
    assert rm.mm_per_px == pytest.approx(0.02) and rm.strip_length_mm == pytest.approx(8.0)
    truth = json.loads((tmp_path / "drop07.truth.json").read_text())
    assert TRUTH_KEYS <= set(truth)
    assert truth["drop_radius_mm"] == 0.9 and truth["impact_velocity_m_s"] == 1.2
    assert truth["final_state"] == "open"
    # the state is the shared rule on the written truth's last frame (not a label)
    from pipeline.geometry import classify, encapsulation_of, wet_polyline
    fr = pd.read_csv(tmp_path / "drop07.truth_frames.csv").iloc[-1]
    cl_ = pd.read_csv(tmp_path / "drop07.truth_centerline.csv")
    cl_ = cl_[cl_.frame == fr.frame]
    wet_ = wet_polyline(cl_[["x_mm", "z_mm"]].to_numpy(), fr.contact_left_mm, fr.contact_right_mm,
                        s_nodes=cl_.s_mm.to_numpy())
    e = encapsulation_of(wet_, (fr.liquid_x_mm, fr.liquid_z_mm))
    assert truth["encapsulation"] == pytest.approx(e, abs=1e-6) and classify(e) == truth["final_state"]
    assert truth["impact_time_s"] == pytest.approx(truth["impact_frame"] / 10000.0)
    frames = pd.read_csv(tmp_path / "drop07.truth_frames.csv")
    assert {"frame", "time_s", "drop_x_mm", "drop_z_mm", "contact_left_mm", "contact_right_mm",
            "spreading_mm"} <= set(frames.columns)
    assert len(frames) == 90 and np.allclose(frames.time_s, frames.frame / 10000.0)
    wet = frames.spreading_mm.notna()
    assert (frames.frame[wet] > truth["impact_frame"]).all() and (frames.frame[~wet] < truth["impact_frame"]).all()
    assert np.allclose(frames.spreading_mm[wet], frames.contact_right_mm[wet] - frames.contact_left_mm[wet])
    assert truth["spreading_max_mm"] == pytest.approx(frames.spreading_mm.max())
    cl = pd.read_csv(tmp_path / "drop07.truth_centerline.csv")
    assert list(cl.columns) == ["frame", "s_mm", "x_mm", "z_mm"]
    first = cl[cl.frame == 0]
    assert first.x_mm.iloc[0] == 0 and first.z_mm.abs().max() == 0       # origin: left end in frame 0
    assert np.allclose(np.diff(first.s_mm), first.s_mm.iloc[1])          # evenly spaced
    with open_recording(out) as rec:
        assert len(rec) == 90 and rec.frame_shape == (256, 512)
        assert rec.frame_rate == pytest.approx(10000.0)
        f = rec.get_frame(0)
    # the strip, darker than the background, lies at the row of the truth origin
    col0, row0 = truth["origin_px"]
    assert f[int(round(row0)), int(col0) + 50] < 0.4 * f[5, 5]


def test_synth_high_depth_no_scale_reflective(tmp_path):
    out = tmp_path / "d16.tif"
    rc = main(["synth", "--out", str(out), "--frames", "30", "--bit-depth", "16", "--no-scale",
               "--support", "reflective", "--lighting", "frontlit", "--dust", "5"])
    assert rc == 0
    meta = json.loads((tmp_path / "d16.json").read_text())
    assert "mm_per_px" not in meta and meta["strip_length_mm"] == 8.0
    with open_recording(out) as rec:
        f = rec.get_frame(3)
        assert f.dtype == np.uint16 and rec.bit_depth == 16 and f.max() > 4096


def test_synth_clear_drop_options_reach_the_frames(tmp_path):
    """--rim-level / --drop-level: the falling drop's outline ring is brighter than its body."""
    out = tmp_path / "clear"
    rc = main(["synth", "--out", str(out) + "/", "--frames", "14", "--lighting", "frontlit", "--noise", "0",
               "--drop-level", "0.2", "--rim-level", "0.8", "--rim-width", "0.1", "--spot-size", "0.1"])
    assert rc == 0
    truth = json.loads((tmp_path / "clear.truth.json").read_text())
    tf = pd.read_csv(tmp_path / "clear.truth_frames.csv")
    with open_recording(out) as rec:
        f = rec.get_frame(3).astype(float) / 255
    row = tf[tf.frame == 3].iloc[0]
    col0, row0 = truth["origin_px"]
    mpp = json.loads((tmp_path / "clear.json").read_text())["mm_per_px"]
    cx, cy = col0 + row.drop_x_mm / mpp, row0 - row.drop_z_mm / mpp
    r = row.drop_radius_mm / mpp
    ring = f[int(round(cy + r - 0.05 * r)), int(round(cx))]      # the bottom of the rim
    body = f[int(round(cy + 0.5 * r)), int(round(cx))]
    assert ring > 0.6 and abs(body - 0.2) < 0.05


def test_synth_texture_option_reaches_the_frames(tmp_path):
    """--texture: over the background of the first frame (noise 0) the frame with it departs from the
    one without by about the given fraction; an impossible strength is refused."""
    levels = {}
    for tex in ("0", "0.1"):
        out = tmp_path / f"t{tex}"
        rc = main(["synth", "--out", str(out) + "/", "--frames", "14", "--noise", "0", "--gradient", "0",
                   "--texture", tex])
        assert rc == 0
        with open_recording(out) as rec:
            f = rec.get_frame(0).astype(float)
        levels[tex] = f
    plain = levels["0"]
    bg = np.abs(plain - np.median(plain)) <= 3.0      # the background (a gradient of 3 % down the image)
    assert bg.mean() > 0.5
    rel = levels["0.1"][bg] / plain[bg] - 1.0
    assert np.std(rel[np.isfinite(rel)]) == pytest.approx(0.1, rel=0.3)
    assert main(["synth", "--out", str(tmp_path / "bad") + "/", "--texture", "0.9"]) == 2


def test_synth_satellite_option_reaches_the_frames(tmp_path):
    """--satellite: a dark disc of that radius trails the drop by --satellite-gap radii in the first
    frame (backlit, noise 0) where the plain recording shows the background; an impossible gap is
    refused."""
    frames = {}
    for sat in ("0", "0.4"):
        out = tmp_path / f"s{sat}"
        rc = main(["synth", "--out", str(out) + "/", "--frames", "14", "--noise", "0", "--height", "400",
                   "--satellite", sat, "--satellite-gap", "2.2"])
        assert rc == 0
        with open_recording(out) as rec:
            frames[sat] = rec.get_frame(0).astype(float)
    from pipeline.synth import Scenario
    sc = Scenario(n_frames=14, height_px=400)
    col0, row0 = sc.origin_px
    x, z = sc.drop_center_mm(0.0)
    cx, cy = col0 + x / sc.mm_per_px, row0 - (z + 2.2 * sc.drop_radius_mm) / sc.mm_per_px
    r = 0.4 * sc.drop_radius_mm / sc.mm_per_px
    ring = (int(round(cy)), int(round(cx + 0.85 * r)))       # inside the satellite, off its spot
    assert frames["0.4"][ring] < 0.5 * frames["0"][ring]
    above = (int(round(cy - 1.5 * r)), int(round(cx)))       # above it: background in both
    assert abs(frames["0.4"][above] - frames["0"][above]) < 3
    assert main(["synth", "--out", str(tmp_path / "bad") + "/", "--satellite", "0.4", "--satellite-gap", "1.2"]) == 2


def test_synth_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "bad.avi"
    rc = main(["synth", "--out", str(out), "--radius-mm", "-1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "drop_radius_mm" in err and len(err.splitlines()) == 1
    rc = main(["synth", "--out", str(out), "--bit-depth", "12"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "8-bit" in err
    assert list(tmp_path.iterdir()) == []


def test_cli_presets_are_the_scenario_presets():
    from pipeline.synth.commands import PRESET_NAMES
    from pipeline.synth.scenario import PRESETS
    assert set(PRESET_NAMES) == set(PRESETS)


def test_sidecar_names_for_files_and_folders(tmp_path):
    from pipeline.synth import sidecar_paths
    p = sidecar_paths(tmp_path / "drop07.mraw")
    assert p["meta"] == tmp_path / "drop07.json" and p["truth"] == tmp_path / "drop07.truth.json"
    q = sidecar_paths(str(tmp_path / "drop07") + "/")
    assert q["meta"] == tmp_path / "drop07.json"
    assert q["truth_centerline"] == tmp_path / "drop07.truth_centerline.csv"


def test_lossless_video_holds_the_rendered_frames_and_lossy_does_not(tmp_path):
    from pipeline.synth import Optics, Scenario, render_frames
    args = ["--frames", "12", "--impact-frame", "6", "--seed", "2"]
    assert main(["synth", "--out", str(tmp_path / "a.avi"), *args]) == 0
    assert main(["synth", "--out", str(tmp_path / "b.avi"), *args, "--codec", "mjpg", "--quality", "40"]) == 0
    want = list(render_frames(Scenario(n_frames=12, impact_frame=6.0), Optics(), seed=2))
    with open_recording(tmp_path / "a.avi") as a, open_recording(tmp_path / "b.avi") as b:
        for k in (0, 8):
            assert np.array_equal(a.get_frame(k), want[k])
            err = b.get_frame(k).astype(float) - want[k]
            assert 0.3 < np.sqrt(np.mean(err ** 2)) < 10
