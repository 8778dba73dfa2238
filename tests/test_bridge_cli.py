"""`pipeline run` / `pipeline sweep` on the command line: errors, grid results, cache."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from pipeline.cli import main


def test_run_bad_manifest_is_one_line_exit_2(tmp_path, capsys):
    rc = main(["run", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "out")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.csv" in err[0] and "manifest not found" in err[0]
    m = tmp_path / "m.csv"
    m.write_text("id,video\nd 1,a.avi\n")
    assert main(["run", str(m), "--out", str(tmp_path / "out")]) == 2
    assert "id 'd 1'" in capsys.readouterr().err
    assert not (tmp_path / "out" / "experiments.csv").exists()


def test_run_missing_video_is_a_failed_row(tmp_path, capsys):
    m = tmp_path / "m.csv"
    m.write_text("id,video,strip_length_mm\nd1,missing.avi,10\n")
    rc = main(["run", str(m), "--out", str(tmp_path / "out"), "--workers", "1"])
    assert rc == 1
    ex = pd.read_csv(tmp_path / "out" / "experiments.csv")
    assert ex["status"].item().startswith("video:") and "missing.avi" in ex["status"].item()
    assert (tmp_path / "out" / "report" / "index.html").is_file()


def test_sweep_grid_equals_direct_simulations_and_is_cached(tmp_path):
    from pipeline.sim import Scene, simulate
    out = tmp_path / "sw"
    args = [sys.executable, "-m", "pipeline", "sweep", "--out", str(out), "--spreading", "2:4:3", "--length", "4.6",
            "--area", "1.5", "--duration", "1.5", "--segments", "20", "--drag", "1.04", "--workers", "2"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-1500:]
    df = pd.read_csv(out / "sweep.csv")
    assert len(df) == 3 and (df["status"] == "ok").all()
    assert (out / "phase_diagram.png").stat().st_size > 1000
    info = json.loads((out / "sweep.json").read_text())
    assert info["area"] == 1.5 and info["n_failed"] == 0
    for _, row in df.iterrows():
        res = simulate(Scene.from_dict({"strip": {"length": 4.6, "segments": 20},
                                        "drop": {"area": 1.5, "spreading": row["spreading"], "center": 2.3},
                                        "forces": {"drag": 1.04}, "run": {"duration": 1.5, "n_output": 11}}))
        assert res.final_state == row["final_state"]
        assert res.encapsulation == pytest.approx(row["encapsulation"], rel=1e-9)
    stamp = {p.name: p.stat().st_mtime_ns for p in (out / "points").iterdir()}
    r2 = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r2.returncode == 0
    assert {p.name: p.stat().st_mtime_ns for p in (out / "points").iterdir()} == stamp   # nothing recomputed
    pd.testing.assert_frame_equal(pd.read_csv(out / "sweep.csv"), df)


def test_sweep_refuses_a_bad_range(capsys, tmp_path):
    assert main(["sweep", "--out", str(tmp_path), "--spreading", "2:4"]) == 2
    assert "LO:HI:N" in capsys.readouterr().err
