"""``pipeline sweep``: the simulator over a grid, the predicted phase diagram.

The grid spans Delta / l_ec (the spreading the impact produces; through the
law, the Weber number) and L / l_ec at fixed A / l_ec^2, gravity G, drag and
duration.  Each grid point is one simulation, run on the same executor as
``pipeline run``; results are cached per point in ``DIR/points/``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.bridge.cache import cache_key, code_digest
from pipeline.bridge.executors import Executor, SerialExecutor
from pipeline.bridge.scene import seed_drag
from pipeline.errors import ParameterError
from pipeline.outputs import atomic_output_dir, write_json


def parse_range(text: str, name: str) -> np.ndarray:
    """``LO:HI:N`` -> N evenly spaced values (``LO`` alone: one value)."""
    parts = str(text).split(":")
    try:
        if len(parts) == 1:
            return np.array([float(parts[0])])
        if len(parts) == 3:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1 or not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError
            return np.linspace(lo, hi, n)
    except ValueError:
        pass
    raise ParameterError(f"{name} must be LO:HI:N (e.g. 2:5:7) or one number, got {text!r}")


def _point_job(job: dict) -> dict:
    from pipeline.bridge.simulate import run_scene
    res = run_scene(job["scene"], source=f"sweep point {job['name']}")
    return {"final_state": res.final_state, "encapsulation": float(res.encapsulation),
            "wall_time_s": float(res.wall_time_s), "steps": int(res.steps), "events": list(res.events or [])}


def run_sweep(out: str | Path, spreading: np.ndarray | str = "1.5:5:8", length: np.ndarray | str = "4.6",
              area: float = 1.5, gravity: float = 0.0, support: bool = False, drag: float | None = None,
              duration: float = 8.4, segments: int = 40, executor: Executor | None = None,
              experiments: pd.DataFrame | None = None, quiet: bool = False) -> pd.DataFrame:
    """Simulate every (Delta / l_ec, L / l_ec) of the grid; write DIR/sweep.csv, sweep.json, phase_diagram.png.

    Parameters
    ----------
    out : path
        Output folder.
    spreading, length : ndarray or "LO:HI:N"
        Grid axes Delta / l_ec and L / l_ec.
    area, gravity, duration : float
        A / l_ec^2, G, simulated time [tau].
    drag : float or None
        Drag coefficient; None: the seed's, read as 1.04 (l_ec / L)^2 at each L.
    support : bool
        Rigid support at z = 0.
    segments : int
    executor : Executor, optional
    experiments : DataFrame, optional
        experiments.csv of a run, placed on the diagram.

    Returns
    -------
    DataFrame
        One row per grid point: spreading, length, final_state, encapsulation, wall_time_s, status.
    """
    sp = parse_range(spreading, "--spreading") if isinstance(spreading, str) else np.asarray(spreading, float)
    ln = parse_range(length, "--length") if isinstance(length, str) else np.asarray(length, float)
    if not area > 0:
        raise ParameterError(f"--area must be > 0, got {area}")
    if not duration > 0:
        raise ParameterError(f"--duration must be > 0, got {duration}")
    out = Path(out)
    executor = executor or SerialExecutor()
    points, jobs = [], []
    cache_dir = out / "points"
    for L in ln:
        for d in sp:
            if not 0 < d < L:
                points.append({"spreading": d, "length": L, "final_state": None, "encapsulation": None,
                               "wall_time_s": None, "status": "wet zone not shorter than the strip"})
                continue
            forces: dict = {"drag": seed_drag(float(L)) if drag is None else float(drag)}
            if gravity > 0:
                forces["gravity"] = gravity
            if support:
                forces["support"] = True
            scene = {"strip": {"length": float(L), "segments": int(segments)},
                     "drop": {"area": float(area), "spreading": float(d), "center": float(L) / 2},
                     "forces": forces, "run": {"duration": float(duration), "n_output": 11}}
            key = cache_key(stage="sweep", scene=scene, code=code_digest("simulate"))
            name = f"d{d:.4g}_L{L:.4g}"
            p = cache_dir / f"{key[:20]}.json"
            try:
                hit = json.loads(p.read_text())
                if hit.get("cache_key") == key:
                    points.append({"spreading": d, "length": L, **hit["result"], "status": "ok"})
                    continue
            except (OSError, ValueError, KeyError):
                pass
            points.append(None)
            jobs.append({"scene": scene, "name": name, "key": key, "index": len(points) - 1, "d": d, "L": L,
                         "path": str(p)})
    from pipeline.bridge.batch import _map_with_progress
    for j, res in _map_with_progress(executor, _point_job, jobs, "sweep", quiet, unit="grid point", name="name"):
        if res.ok:
            r = {k: res.value[k] for k in ("final_state", "encapsulation", "wall_time_s")}
            write_json(j["path"], {"cache_key": j["key"], "scene": j["scene"], "result": r})
            points[j["index"]] = {"spreading": j["d"], "length": j["L"], **r, "status": "ok"}
        else:
            points[j["index"]] = {"spreading": j["d"], "length": j["L"], "final_state": None,
                                  "encapsulation": None, "wall_time_s": None, "status": res.error}
    df = pd.DataFrame(points, columns=["spreading", "length", "final_state", "encapsulation", "wall_time_s", "status"])
    from pipeline.sim import ENCAPSULATION_THRESHOLD
    info = {"encapsulation_threshold": ENCAPSULATION_THRESHOLD, "area": area, "gravity": gravity, "support": support,
            "drag": drag if drag is not None else "1.04 (l_ec / L)^2", "duration": duration,
            "segments": segments, "n_points": len(df), "n_failed": int((df["status"] != "ok").sum())}
    from pipeline.report.figures import phase_diagram
    ex = experiments if experiments is not None else pd.DataFrame(columns=["id", "final_state_observed"])
    png = phase_diagram(df[df["status"] == "ok"], ex, area, threshold=ENCAPSULATION_THRESHOLD)
    out.mkdir(parents=True, exist_ok=True)
    # the grid files replace the old ones together; cached points stay in points/
    tmp_target = out / "grid"
    with atomic_output_dir(tmp_target) as tmp:
        df.to_csv(tmp / "sweep.csv", index=False)
        write_json(tmp / "sweep.json", info)
        (tmp / "phase_diagram.png").write_bytes(png)
    for name in ("sweep.csv", "sweep.json", "phase_diagram.png"):
        (tmp_target / name).replace(out / name)
    tmp_target.rmdir()
    return df
