"""End to end: `pipeline run` on a subset of data/demo against the synthetic truth.

One run on local processes (the results, the cache, the contract, the report
in Chromium), then the same recordings on a local Dask cluster.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import CHECK_CONTRACT, REPO

DEMO = REPO / "data" / "demo"


def demo_truth() -> dict:
    p = DEMO / "truth.json"
    if not p.is_file():
        pytest.fail(f"{p} missing: generate it with python -m pipeline.bridge.demo_data")
    return json.loads(p.read_text())


#: the subset: smallest and largest radius, slow and fast, both final states
#: (r16_faster, whose wet zone covers 90 % of the strip, is left to the demo)
E2E_IDS = ("r10_slow", "r10_fast", "r16_slow", "r16_fast")


def subset(truth: dict) -> list[str]:
    ids = [i for i in E2E_IDS if i in truth["recordings"]]
    assert len(ids) == len(E2E_IDS), f"data/demo lacks some of {E2E_IDS}: regenerate it"
    states = {truth["recordings"][i]["final_state_true"] for i in ids}
    assert states == {"open", "encapsulated"}, f"the subset should hold both final states, has {states}"
    return ids


def write_subset(tmp: Path, ids: list[str], with_bad: bool = True) -> Path:
    man = pd.read_csv(DEMO / "manifest.csv")
    keep = man[man["id"].isin(ids) | (with_bad & (man["expected_status"] != "ok"))].copy()
    keep["video"] = [str((DEMO / v).resolve()) for v in keep["video"]]
    p = tmp / "manifest.csv"
    keep.to_csv(p, index=False)
    return p


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    truth = demo_truth()
    tmp = tmp_path_factory.mktemp("e2e")
    ids = subset(truth)
    manifest = write_subset(tmp, ids)
    out = tmp / "run"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pipeline", "run", str(manifest), "--out", str(out), "--workers", "2"],
                       capture_output=True, text=True, timeout=600)
    return {"truth": truth, "ids": ids, "manifest": manifest, "out": out, "proc": r,
            "wall": time.perf_counter() - t0, "tmp": tmp}


def test_run_follows_contract_and_reports_the_bad_recording(local_run):
    r, out = local_run["proc"], local_run["out"]
    assert r.returncode == 1, r.stderr[-2000:]          # the bad recording failed, the others did not
    assert "report:" in r.stdout and "recordings done" in r.stderr
    c = subprocess.run([sys.executable, str(CHECK_CONTRACT), "run", str(out)], capture_output=True, text=True)
    assert c.returncode == 0, c.stdout
    ex = pd.read_csv(out / "experiments.csv")
    ok = ex[ex["status"] == "ok"]
    assert sorted(ok["id"]) == sorted(local_run["ids"])
    bad = ex[ex["status"] != "ok"]
    assert len(bad) == 1 and "bad" in bad["id"].item() and bad["status"].item().startswith("track:")


def test_tracked_values_against_truth(local_run):
    ex = pd.read_csv(local_run["out"] / "experiments.csv").set_index("id")
    for rid in local_run["ids"]:
        t = json.loads((DEMO / f"{rid}.truth.json").read_text())
        row = ex.loc[rid]
        assert row["drop_radius_mm"] == pytest.approx(t["drop_radius_mm"], rel=0.03), rid
        assert row["impact_velocity_m_s"] == pytest.approx(t["impact_velocity_m_s"], rel=0.05), rid
        assert row["spreading_measured_mm"] == pytest.approx(
            t["spreading_max_mm"], abs=max(0.1, 0.02 * t["spreading_max_mm"])), rid
        # one open/encapsulated rule (pipeline.geometry) for tracker and simulator: the tracked final
        # state is the truth's, and the tracked shape with the wet zone held at maximal spreading
        # (as simulated) gives the simulator's encapsulation
        tr = local_run["truth"]["recordings"][rid]
        assert row["final_state_observed"] == t["final_state"], rid
        assert row["final_state_observed_sim_rule"] == t["final_state"], rid
        assert row["encapsulation_observed_sim_rule"] == pytest.approx(tr["encapsulation_true"], abs=0.05), rid


def test_fit_recovers_the_true_law(local_run):
    fit = json.loads((local_run["out"] / "fit.json").read_text())
    law = local_run["truth"]["law"]
    a = fit["prefactor"]
    assert abs(a["value"] - law["prefactor"]) < max(4 * a["stderr"], 0.02 * law["prefactor"])
    for k, v in fit["delta0_mm"].items():
        assert abs(v["value"] - law["delta0_mm"][k]) < max(4 * v["stderr"], 0.08), k


def test_predictions_against_the_simulator_truth(local_run):
    out, truth = local_run["out"], local_run["truth"]
    ex = pd.read_csv(out / "experiments.csv").set_index("id")
    for rid in local_run["ids"]:
        tr = truth["recordings"][rid]
        row = ex.loc[rid]
        # Delta predicted from the tracked U through the fitted law, against the Delta that was simulated
        assert row["spreading_predicted_mm"] == pytest.approx(tr["spreading_true_mm"], abs=0.15), rid
        assert row["final_state_predicted"] == tr["final_state_true"], rid
        # the same simulator, nearly the same scene: the shapes agree to a small fraction of L
        assert row["shape_error"] < 0.05, rid
        comp = json.loads((out / "recordings" / rid / "comparison.json").read_text())
        nm = comp["numerics"]
        assert nm["error_coarse"] > 0 and nm["error_nominal"] > 0
        assert set(comp["sensitivity"]["final_state"]) == {"minus", "nominal", "plus"}
        assert comp["sensitivity"]["spreading_mm"]["minus"] < row["spreading_predicted_mm"] \
            < comp["sensitivity"]["spreading_mm"]["plus"]


def test_shape_error_tells_the_final_states_apart(local_run):
    """The 0.05 L used above is well below the distance between an open and an encapsulated shape."""
    from pipeline.bridge.compare import shape_error
    out, truth = local_run["out"], local_run["truth"]
    L = truth["strip"]["strip_length_mm"]

    def observed(rid):
        cl = pd.read_csv(out / "recordings" / rid / "track" / "centerline.csv")
        return cl[cl["frame"] == cl["frame"].max()][["x_mm", "z_mm"]].to_numpy(float)

    def predicted(rid):
        return pd.read_csv(out / "recordings" / rid / "simulation" / "predicted_final_mm.csv")[
            ["x_mm", "z_mm"]].to_numpy(float)
    states = {i: truth["recordings"][i]["final_state_true"] for i in local_run["ids"]}
    for a in local_run["ids"]:
        for b in local_run["ids"]:
            if states[a] != states[b]:
                assert shape_error(observed(a), predicted(b), L) > 0.1, (a, b)


def test_rerun_reads_the_cache_and_resumes(local_run):
    out, manifest = local_run["out"], local_run["manifest"]
    before = pd.read_csv(out / "experiments.csv")
    victim = local_run["ids"][0]
    (out / "recordings" / victim / "comparison.json").unlink()   # as if interrupted before it finished
    from pipeline.bridge.batch import run_manifest
    from pipeline.bridge.executors import SerialExecutor
    t0 = time.perf_counter()
    res = run_manifest(manifest, out, executor=SerialExecutor(), report=False, quiet=True)
    assert res.n_cached == len(local_run["ids"]) - 1
    assert time.perf_counter() - t0 < 0.5 * local_run["wall"]
    after = res.experiments
    cols = ["id", "spreading_predicted_mm", "final_state_predicted", "shape_error", "status"]
    pd.testing.assert_frame_equal(before[cols].reset_index(drop=True), after[cols].reset_index(drop=True),
                                  check_exact=False, rtol=1e-6)


def test_changed_code_is_not_served_from_the_cache(local_run, tmp_path, monkeypatch):
    """The track and compare keys hold a digest of the code behind them: after a tracker change the
    same recording is tracked again instead of read back (a rerun without the change is cached)."""
    import pipeline.bridge.batch as batch
    from pipeline.bridge.executors import SerialExecutor
    from pipeline.bridge.scene import BridgeSettings

    manifest = write_subset(tmp_path, local_run["ids"][:1], with_bad=False)
    kw = dict(law=local_run["out"] / "fit.json", settings=BridgeSettings(sensitivity_sigma=0.0, numerics=False),
              executor=SerialExecutor(), report=False, quiet=True)
    out = tmp_path / "o"
    assert batch.run_manifest(manifest, out, **kw).n_cached == 0
    assert batch.run_manifest(manifest, out, **kw).n_cached == 1
    real = batch.code_digest
    monkeypatch.setattr(batch, "code_digest", lambda stage: real(stage) + ("-changed" if stage == "track" else ""))
    assert batch.run_manifest(manifest, out, **kw).n_cached == 0


def test_report_opens_with_every_figure(local_run):
    from test_report import load_check
    page = local_run["out"] / "report" / "index.html"
    html = page.read_text()
    n = html.count("<img ")
    # per recording at least: frames, final shape, overlays, Delta(t)
    assert n >= 4 * len(local_run["ids"]) + 3
    images, broken, text = load_check(page, local_run["tmp"])
    assert images == n and broken == 0, text
    for rid in local_run["ids"]:
        assert f"{rid} — " in html


def test_dask_cluster_gives_the_local_results(local_run, tmp_path):
    from dask.distributed import LocalCluster

    from pipeline.bridge.batch import run_manifest
    from pipeline.bridge.executors import DaskExecutor
    from pipeline.bridge.scene import BridgeSettings
    ids = local_run["ids"][:2]
    manifest = write_subset(tmp_path, ids, with_bad=False)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        ex = DaskExecutor(cluster.scheduler_address)
        try:
            res = run_manifest(manifest, tmp_path / "dask", law=local_run["out"] / "fit.json",
                               settings=BridgeSettings(sensitivity_sigma=0.0, numerics=False), executor=ex,
                               report=False, quiet=True)
        finally:
            ex.close()
    assert res.exit_code == 0 and res.n_cached == 0
    local = pd.read_csv(local_run["out"] / "experiments.csv").set_index("id").loc[ids]
    dask = res.experiments.set_index("id").loc[ids]
    # equal up to the tracker's floating-point reductions, which depend on the number of threads
    # a process runs (about 1e-5 relative between a pool process and a Dask thread)
    for c in ("drop_radius_mm", "impact_velocity_m_s", "spreading_measured_mm", "spreading_predicted_mm"):
        np.testing.assert_allclose(dask[c].astype(float), local[c].astype(float), rtol=2e-4, err_msg=c)
    np.testing.assert_allclose(dask["shape_error"].astype(float), local["shape_error"].astype(float),
                               rtol=0.05, atol=1e-4)
    assert list(dask["final_state_predicted"]) == list(local["final_state_predicted"])
