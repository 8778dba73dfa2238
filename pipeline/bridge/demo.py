"""``pipeline demo``: the whole chain on the bundled data/demo -> reports/demo/.

Without data/demo/manifest.csv the demo falls back on the seed's figure-5
scenes (A / l_ec^2 = 1.5, L / l_ec = 4.6, drag 1.04, Delta / l_ec = 2.5 and 4,
8.4 tau; no gravity, no support, strip flat and at rest, drop centred) and
writes their summaries and a small report.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pandas as pd

from pipeline.outputs import atomic_output_dir, write_json

REPO_ROOT = Path(__file__).resolve().parents[2]
DEMO_DIR = REPO_ROOT / "data" / "demo"

#: seed figure 5: (name, Delta / l_ec, final state the seed reports, drag)
#: the drag as printed (1.04) and as read by docs/sim.md (1.04 (l_ec / L)^2)
FIG5 = (("fig5a_delta2.5", 2.5, "open", 1.04), ("fig5b_delta4", 4.0, "encapsulated", 1.04),
        ("fig5a_delta2.5_weak_drag", 2.5, "open", 1.04 / 4.6 ** 2),
        ("fig5b_delta4_weak_drag", 4.0, "encapsulated", 1.04 / 4.6 ** 2))


def fig5_scene(delta: float, segments: int = 60, drag: float = 1.04) -> dict:
    """The seed's figure-5 scene (contracts.md layout)."""
    return {"strip": {"length": 4.6, "segments": segments},
            "drop": {"area": 1.5, "spreading": float(delta)},
            "forces": {"drag": float(drag)},
            "run": {"duration": 8.4, "n_output": 9}}


def run_fig5(out: str | Path) -> pd.DataFrame:
    """Simulate the two figure-5 scenes into ``out`` with a small report. Returns the table."""
    from pipeline.report import figures as F
    from pipeline.report.html import img, page, table
    from pipeline.bridge.simapi import Scene, simulate, write_outputs

    out = Path(out)
    rows, figs = [], []
    with atomic_output_dir(out) as tmp:
        for name, delta, seed_state, drag in FIG5:
            res = simulate(Scene.from_dict(fig5_scene(delta, drag=drag), name=name), progress=False)
            write_outputs(res, tmp / name)
            rows.append({"scene": name, "spreading_over_l_ec": delta, "drag": drag, "final_state": res.final_state,
                         "final_state_seed": seed_state, "agrees": res.final_state == seed_state,
                         "encapsulation": float(res.encapsulation), "wall_time_s": float(res.wall_time_s),
                         "steps": int(res.steps)})
            k = [0, len(res.t) // 4, len(res.t) // 2, 3 * len(res.t) // 4, len(res.t) - 1]
            figs.append(img(F.shapes([(res.x[i], f"t = {res.t[i]:.1f} tau", "-") for i in k],
                                     f"{name}: Delta = {delta} l_ec -> {res.final_state} (seed: {seed_state})"),
                            name))
        df = pd.DataFrame(rows)
        df.to_csv(tmp / "summary.csv", index=False)
        write_json(tmp / "summary.json", {"scenes": rows, "initial_state": "strip flat and at rest, drop centred",
                                          "note": "data/demo not found: seed figure-5 fallback"})
        sections = ["<p>data/demo has no recordings yet: this demo runs the simulator on the seed's figure-5 "
                    "scenes (A / l_ec^2 = 1.5, L / l_ec = 4.6, no gravity, no support; strip flat and "
                    "at rest, drop centred; 8.4 tau), with the drag as printed (1.04) and as 1.04 (l_ec / L)^2 "
                    "(docs/sim.md).</p>", table(df), "<div class='row'>" + "".join(figs) + "</div>"]
        (tmp / "report").mkdir()
        (tmp / "report" / "index.html").write_text(page("Demo: seed figure 5", sections), encoding="utf-8")
        df.to_csv(tmp / "report" / "summary.csv", index=False)
    return df


def run_demo(out: str | Path = "reports/demo", workers: int | None = None, scheduler: str | None = None,
             manifest: str | Path | None = None) -> int:
    """Run the chain on data/demo (or the figure-5 fallback) and print where the report is."""
    t0 = time.perf_counter()
    manifest = Path(manifest) if manifest else DEMO_DIR / "manifest.csv"
    out = Path(out)
    if not manifest.is_file():
        print(f"demo: {manifest} not found; running the seed's figure-5 scenes instead", file=sys.stderr)
        df = run_fig5(out)
        for _, r in df.iterrows():
            print(f"{r['scene']}: {r['final_state']} (seed: {r['final_state_seed']})")
        print(f"report: {(out / 'report' / 'index.html').resolve()} ({time.perf_counter() - t0:.1f} s)")
        weak = df[df["scene"].str.endswith("weak_drag")]
        return 0 if weak["agrees"].all() else 1
    from pipeline.bridge.batch import run_manifest
    from pipeline.bridge.executors import make_executor
    ex = make_executor(workers, scheduler)
    try:
        res = run_manifest(manifest, out, executor=ex, sweep="auto", sweep_points=8)
    finally:
        ex.close()
    from pipeline.bridge.commands import _print_result
    _print_result(res)
    bad = res.experiments[res.experiments["status"] != "ok"]
    head = pd.read_csv(manifest, nrows=0).columns
    expected_bad = set(pd.read_csv(manifest).query("expected_status != 'ok'")["id"]) \
        if "expected_status" in head else set()
    intended = [i for i in bad["id"] if i in expected_bad]
    unexpected = [i for i in bad["id"] if i not in expected_bad]
    msg = f"demo finished in {time.perf_counter() - t0:.1f} s"
    if intended:
        msg += f"; failed as intended: {', '.join(intended)}"
    if unexpected:
        msg += f"; FAILED unexpectedly: {', '.join(unexpected)}"
    print(msg)
    return 1 if unexpected else 0
