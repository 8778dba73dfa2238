"""End-to-end: ``pipeline simulate`` writes the contract's outputs; bad scenes fail in one line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd

from conftest import CHECK_CONTRACT
from pipeline.cli import main


SCENE = """
[strip]
length = 4.6
segments = 30
[drop]
area = 1.5
spreading = 2.5
[forces]
drag = 1.04
[run]
duration = 1.0
"""


def test_simulate_writes_the_contract_outputs(tmp_path, capsys):
    p = tmp_path / "fig5.toml"
    p.write_text(SCENE)
    out = tmp_path / "out"
    assert main(["simulate", str(p), "--out", str(out)]) == 0
    assert "fig5" in capsys.readouterr().out
    chk = subprocess.run([sys.executable, str(CHECK_CONTRACT), "simulate", str(out)], capture_output=True,
                         text=True)
    assert chk.returncode == 0, chk.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["final_state"] in ("open", "encapsulated") and 0 <= s["encapsulation"] <= 1
    assert s["energy_drift"] is None                 # drag: energy is not conserved
    assert s["max_constraint_error"] < 1e-9
    assert "flat" in s["initial_state"]
    fc = pd.read_csv(out / "final_centerline.csv")
    assert len(fc) == 31
    seg = np.hypot(np.diff(fc.x), np.diff(fc.z))
    np.testing.assert_allclose(seg, 4.6 / 30, rtol=1e-8)
    tr = np.load(out / "trajectory.npz")
    assert tr["x"].shape == (len(tr["t"]), 31, 2) and tr["contact"].shape == (len(tr["t"]), 2, 2)
    assert tr["t"][0] == 0 and tr["t"][-1] == 1.0
    np.testing.assert_allclose(tr["x"][-1], fc[["x", "z"]].to_numpy(), atol=1e-9)
    csv = pd.read_csv(out / "trajectory.csv")
    assert list(csv.columns) == ["t", "node", "s", "x", "z"] and len(csv) == 31 * len(tr["t"])


def test_impossible_scene_fails_in_one_line(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(SCENE.replace("spreading = 2.5", "spreading = 5.0"))
    out = tmp_path / "out"
    assert main(["simulate", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "spreading" in err[0] and "exceeds" in err[0]
    assert not out.exists()


def test_bundled_scenes_load():
    from pathlib import Path
    from pipeline.sim import Scene

    folder = Path(__file__).resolve().parents[1] / "data" / "scenes"
    scenes = sorted(folder.glob("*.toml"))
    assert len(scenes) >= 4
    for f in scenes:
        sc = Scene.from_toml(f)
        assert sc.strip.segments >= 2
