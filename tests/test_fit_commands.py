"""End-to-end: ``pipeline fit`` on CSV files (contract check, exit codes, no partial output)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from pipeline.cli import main
from pipeline.fit.synthetic import Truth, synthetic_table

CHECK_CONTRACT = Path(__file__).resolve().parents[2] / "shared" / "tools" / "check_contract.py"
TRUTH = Truth(0.32, 0.5, (1.2, 1.5, 1.6, 1.85), (2.04, 2.20, 1.96, 3.68), 10, 0.08)


def _contract(outdir) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(CHECK_CONTRACT), "fit", str(outdir)], capture_output=True, text=True)


def test_fit_command_writes_contract_outputs(tmp_path, capsys):
    csv = tmp_path / "drops.csv"
    synthetic_table(TRUTH, np.random.default_rng(0)).drop(columns="series").to_csv(csv, index=False)
    out = tmp_path / "fit"
    assert main(["fit", str(csv), "--out", str(out), "--free-exponent"]) == 0
    r = _contract(out)
    assert r.returncode == 0, r.stdout
    d = json.loads((out / "fit.json").read_text())
    assert set(d["delta0_mm"]) == {"1.20", "1.50", "1.60", "1.85"}
    for k, v in d["delta0_mm"].items():
        true = dict(zip(TRUTH.series_names, TRUTH.delta0_mm))[k]
        assert v["ci95"][0] - 3 * v["stderr"] < true < v["ci95"][1] + 3 * v["stderr"]
    assert d["n_points"] == 40 and not d["exponent"]["fixed"]
    for f in ("report.txt", "points.csv", "collapse.png", "residuals.png"):
        assert (out / f).stat().st_size > 100
    assert "prefactor a =" in capsys.readouterr().out


def test_fit_command_robust_reports_flagged_rows(tmp_path, capsys):
    df = synthetic_table(TRUTH, np.random.default_rng(1))
    df.loc[7, "spreading_mm"] += 2.0
    csv = tmp_path / "drops.csv"
    df.to_csv(csv, index=False)
    out = tmp_path / "fit"
    assert main(["fit", str(csv), "--out", str(out), "--robust"]) == 0
    d = json.loads((out / "fit.json").read_text())
    assert "line 9" in [p["row"] for p in d["flagged_points"]]
    assert "line 9" in (out / "report.txt").read_text()


def test_bad_input_one_line_exit_2_and_no_output(tmp_path, capsys):
    df = synthetic_table(TRUTH, np.random.default_rng(2)).drop(columns="radius_mm")
    csv = tmp_path / "drops.csv"
    df.to_csv(csv, index=False)
    out = tmp_path / "fit"
    assert main(["fit", str(csv), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "radius_mm" in err[0] and str(csv) in err[0]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["drops.csv"]


def test_rerun_replaces_previous_output_only_when_complete(tmp_path):
    csv = tmp_path / "drops.csv"
    synthetic_table(TRUTH, np.random.default_rng(3)).to_csv(csv, index=False)
    out = tmp_path / "fit"
    assert main(["fit", str(csv), "--out", str(out)]) == 0
    before = (out / "fit.json").read_text()
    (tmp_path / "bad.csv").write_text("radius_mm,spreading_mm,velocity_m_s\n1.2,abc,1.0\n1.2,3.0,2.0\n")
    assert main(["fit", str(tmp_path / "bad.csv"), "--out", str(out)]) == 2
    assert (out / "fit.json").read_text() == before
