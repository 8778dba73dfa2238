"""``pipeline run``: track every recording, fit the law, simulate, compare.

Three phases (docs/bridge.md "Batch"):

1. track each recording (parallel)                -> DIR/recordings/<id>/track/
2. fit the spreading law on the tracked data, or take ``--law``  -> DIR/fit.json
3. per recording, build the scene, simulate (nominal, Delta +- its
   uncertainty, coarse and fine), compare (parallel)
   -> DIR/recordings/<id>/simulation/, DIR/recordings/<id>/comparison.json

Each result carries a cache key (hash of the input file, its metadata and
the settings); a rerun skips what is done, an interrupted run resumes.  A
failing recording becomes a row whose ``status`` is its error.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from pipeline.bridge.cache import cache_key, code_digest, hash_file, stored_key
from pipeline.bridge.executors import Executor, SerialExecutor, describe_error
from pipeline.bridge.manifest import ManifestRow, read_manifest
from pipeline.bridge.scene import BridgeSettings
from pipeline.errors import InputError, PipelineError
from pipeline.outputs import atomic_output_dir, write_json, write_text

#: experiments.csv columns, in order (contracts.md)
EXPERIMENT_COLUMNS = ("id", "drop_radius_mm", "impact_velocity_m_s", "weber", "spreading_measured_mm",
                      "spreading_predicted_mm", "final_state_observed", "final_state_predicted", "shape_error",
                      "status")
#: further columns written after the contract's
EXTRA_COLUMNS = ("series", "spreading_predicted_stderr_mm", "spreading_prediction_sigma_mm",
                 "encapsulation_predicted", "encapsulation_observed", "encapsulation_observed_sim_rule",
                 "final_state_observed_sim_rule", "final_state_delta_minus", "final_state_delta_plus", "prediction_robust", "numerical_error", "numerical_error_coarse", "sim_wall_time_s",
                 "impact_position_mm", "l_ec_mm", "tau_ms", "length_over_l_ec", "area_over_l_ec2",
                 "spreading_predicted_over_l_ec", "spreading_measured_over_l_ec", "cached")


@dataclass
class RunResult:
    """What a run produced: the table, the fit, warnings and counts."""

    out: Path
    experiments: pd.DataFrame
    fit: dict | None
    warnings: list[dict] = field(default_factory=list)
    n_failed: int = 0
    n_cached: int = 0
    wall_time_s: float = 0.0

    @property
    def exit_code(self) -> int:
        return 1 if self.n_failed else 0


# --------------------------------------------------------------------------- phase 1: track
def _track_job(job: dict) -> dict:
    """Track one recording into ``job['out']`` (worker side). Returns the summary."""
    import warnings as pywarnings

    from pipeline.io import load_metadata
    from pipeline.track import track_recording

    out = Path(job["out"])
    with pywarnings.catch_warnings(record=True) as caught:
        pywarnings.simplefilter("always")
        meta = load_metadata(job["video"], overrides=job["meta"] or None)
        res = track_recording(job["video"], meta=meta, progress=False)
        with atomic_output_dir(out) as tmp:
            res.write(tmp)
            summary = dict(res.summary)
            write_json(tmp / "cache.json", {"cache_key": job["key"], "video": job["video"],
                                           "meta": _meta_dict(meta),
                                           "python_warnings": [str(w.message) for w in caught]})
    return {"summary": summary, "meta": _meta_dict(meta), "python_warnings": [str(w.message) for w in caught]}


def _meta_dict(meta: Any) -> dict:
    if meta is None:
        return {}
    if isinstance(meta, dict):
        return dict(meta)
    try:
        return {k: v for k, v in asdict(meta).items()}
    except TypeError:
        return {k: getattr(meta, k) for k in dir(meta) if not k.startswith("_") and not callable(getattr(meta, k))}


def _sidecar_hash(video: Path) -> str | None:
    """Hash of the metadata sidecar beside a video (``<stem>.json``), None without one."""
    p = video.with_suffix(".json") if video.suffix else video.parent / (video.name + ".json")
    return hash_file(p) if p.is_file() else None


def _track_settings() -> str:
    """The tracker's default settings, as text (part of the track cache key)."""
    from pipeline.track import TrackSettings
    return repr(TrackSettings())


def _read_track_cache(out: Path) -> dict | None:
    try:
        summary = json.loads((out / "summary.json").read_text())
        cache = json.loads((out / "cache.json").read_text())
    except (OSError, ValueError):
        return None
    return {"summary": summary, "meta": cache.get("meta", {}), "python_warnings": cache.get("python_warnings", [])}


# --------------------------------------------------------------------------- phase 2: fit
def group_radii(radius_mm: np.ndarray, rel_gap: float = 0.06) -> list[str]:
    """Series labels for drop radii without a ``series`` column.

    Sorted radii are split where consecutive values differ by more than
    ``rel_gap`` of their mean; each group is labelled by its mean radius,
    e.g. ``"R1.50"``.

    Parameters
    ----------
    radius_mm : ndarray, shape (n,)
    rel_gap : float

    Returns
    -------
    list of str, length n
    """
    r = np.asarray(radius_mm, dtype=float)
    order = np.argsort(r)
    groups = np.zeros(len(r), dtype=int)
    g = 0
    for a, b in zip(order[:-1], order[1:]):
        if r[b] - r[a] > rel_gap * 0.5 * (r[a] + r[b]):
            g += 1
        groups[b] = g
    labels = {k: f"R{np.mean(r[groups == k]):.2f}" for k in range(g + 1)}
    return [labels[k] for k in groups]


def fit_table(rows: list[ManifestRow], tracked: dict[str, dict]) -> pd.DataFrame:
    """The spreading table for the fit (contracts.md ``pipeline fit`` columns) from tracked summaries."""
    recs = []
    for row in rows:
        t = tracked.get(row.id)
        if t is None:
            continue
        s = t["summary"]
        meta = t.get("meta") or {}
        recs.append({"id": row.id, "radius_mm": s.get("drop_radius_mm"), "spreading_mm": s.get("spreading_max_mm"),
                     "velocity_m_s": s.get("impact_velocity_m_s"), "series": row.series,
                     "liquid_density_kg_m3": meta.get("liquid_density_kg_m3") or 998.0,
                     "surface_tension_n_m": meta.get("surface_tension_n_m") or 0.072})
    df = pd.DataFrame(recs)
    if df.empty:
        return df
    if df["series"].isna().any():
        if df["series"].notna().any():
            missing = df.loc[df["series"].isna(), "id"].tolist()
            raise InputError(f"the manifest's series column is empty for {', '.join(missing)}")
        df["series"] = group_radii(df["radius_mm"].to_numpy(float))
    return df


def _fit(rows, tracked, out: Path, law: str | None, warnings: list[dict]) -> tuple[dict, Path, dict]:
    """Fit (or load) the law; write DIR/fit.json (and DIR/fit/ with its figures).

    Returns (fit dict, path of DIR/fit.json, series label of each tracked id).
    """
    from pipeline.fit import fit_spreading_law, load_fit
    if law is not None:
        res = load_fit(law)
        d = res.to_dict()
        write_json(out / "fit.json", d)
        return d, out / "fit.json", {r.id: r.series for r in rows}
    df = fit_table(rows, tracked)
    if len(df) == 0:
        raise PipelineError("no recording was tracked, so the spreading law cannot be fitted "
                            "(give one with --law FIT.json)")
    counts = df["series"].value_counts()
    lone = sorted(counts[counts < 2].index)
    if lone and len(lone) < len(counts):
        ids = df.loc[df["series"].isin(lone), "id"].tolist()
        warnings.append({"id": "", "stage": "fit", "message": f"series {', '.join(map(str, lone))} have a single "
                         f"tracked point ({', '.join(ids)}): left out of the fit; their Delta0 comes from the "
                         "neighbouring radii"})
        df = df[~df["series"].isin(lone)]
    res = fit_spreading_law(df.drop(columns=["id"]))
    with atomic_output_dir(out / "fit") as tmp:
        res.write(tmp)
        (tmp / "data.csv").write_text(df.to_csv(index=False))
    d = res.to_dict()
    for w in d.get("warnings", []) or []:
        warnings.append({"id": "", "stage": "fit", "message": str(w)})
    write_json(out / "fit.json", d)
    return d, out / "fit.json", dict(zip(df["id"], df["series"]))


# --------------------------------------------------------------------------- phase 3: simulate, compare
def _compare_job(job: dict) -> dict:
    from pipeline.bridge.simulate import compare_recording
    return compare_recording(job)


def _progress_printer(total: int, label: str, quiet: bool, unit: str = "recording") -> Callable[[str, str], None]:
    """A step function: one call per finished item; a bar on a terminal, else a line per item on stderr."""
    from pipeline.progress import progress
    bar = progress(total=total, desc=label, unit=unit, delay=0.0)
    state = {"done": 0}

    def step(rid: str, status: str) -> None:
        state["done"] += 1
        bar.update(1)
        if bar.disable and not quiet:
            print(f"{label}: {state['done']}/{total} {unit}s done ({rid}: {status})", file=sys.stderr, flush=True)
        if state["done"] == total:
            bar.close()
    return step


def _map_with_progress(executor: Executor, fn: Callable, jobs: list[dict], label: str, quiet: bool,
                       unit: str = "recording", name: str = "id"):
    """Yield ``(job, result)`` as the executor finishes them, counting each in the progress output."""
    if not jobs:
        return
    step = _progress_printer(len(jobs), label, quiet, unit)
    for i, res in executor.map_unordered(fn, jobs):
        yield jobs[i], res
        step(jobs[i][name], "ok" if res.ok else "failed")


def run_manifest(manifest: str | Path, out: str | Path, law: str | Path | None = None,
                 settings: BridgeSettings = BridgeSettings(), executor: Executor | None = None,
                 report: bool = True, sweep: dict | str | None = None, sweep_points: int = 8,
                 quiet: bool = False) -> RunResult:
    """Run the whole chain on a manifest (``pipeline run``).

    Parameters
    ----------
    manifest : path
        Manifest CSV (contracts.md).
    out : path
        Output folder DIR; results are cached inside it.
    law : path, optional
        A fit.json to use instead of fitting the tracked data.
    settings : BridgeSettings
    executor : Executor, optional
        Default: this process, serially.
    report : bool
        Write DIR/report/.
    sweep : dict or "auto", optional
        Keyword arguments of :func:`pipeline.bridge.sweep.run_sweep` for a phase
        diagram behind the observed recordings; ``"auto"``: a grid of
        ``sweep_points`` Delta values at the recordings' median A / l_ec^2,
        L / l_ec, G and duration; None: no sweep.

    Returns
    -------
    RunResult
    """
    t0 = time.perf_counter()
    rows = read_manifest(manifest)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    executor = executor or SerialExecutor()
    warnings: list[dict] = []
    errors: dict[str, str] = {}
    cached: set[str] = set()

    # phase 1: track -------------------------------------------------------------
    tracked: dict[str, dict] = {}
    jobs, job_rows = [], []
    for row in rows:
        rec_dir = out / "recordings" / row.id
        tdir = rec_dir / "track"
        try:
            key = cache_key(stage="track", input=hash_file(row.video), meta=row.meta,
                            sidecar=_sidecar_hash(row.video), track_settings=_track_settings(),
                            code=code_digest("track"))
        except PipelineError as exc:
            errors[row.id] = f"video: {describe_error(exc)}"
            continue
        if stored_key(tdir / "cache.json") == key and (hit := _read_track_cache(tdir)) is not None:
            tracked[row.id] = hit
            continue
        jobs.append({"id": row.id, "video": str(row.video), "meta": row.meta, "out": str(tdir), "key": key})
        job_rows.append(row)
    for job, res in _map_with_progress(executor, _track_job, jobs, "track", quiet):
        if res.ok:
            tracked[job["id"]] = res.value
        else:
            errors[job["id"]] = f"track: {res.error}"
    for row in rows:
        t = tracked.get(row.id)
        if t:
            for w in t["summary"].get("warnings", []) or []:
                warnings.append({"id": row.id, "stage": "track", "message": str(w)})
            for w in t.get("python_warnings", []) or []:
                warnings.append({"id": row.id, "stage": "track", "message": str(w)})

    # phase 2: fit ---------------------------------------------------------------
    fit: dict | None = None
    fit_path: Path | None = None
    series_of: dict = {}
    try:
        fit, fit_path, series_of = _fit(rows, tracked, out, str(law) if law else None, warnings)
    except PipelineError as exc:
        for rid in tracked:
            errors.setdefault(rid, f"fit: {exc}")
        warnings.append({"id": "", "stage": "fit", "message": str(exc)})

    # phase 3: simulate and compare ---------------------------------------------------
    comparisons: dict[str, dict] = {}
    if fit is not None:
        fit_key = cache_key(fit=fit)
        jobs = []
        for row in rows:
            if row.id in errors or row.id not in tracked:
                continue
            rec_dir = out / "recordings" / row.id
            t = tracked[row.id]
            key = cache_key(stage="compare", track=stored_key(rec_dir / "track" / "cache.json"), fit=fit_key,
                            settings=settings.to_dict(), series=series_of.get(row.id), code=code_digest("simulate"))
            if stored_key(rec_dir / "comparison.json") == key:
                try:
                    comparisons[row.id] = json.loads((rec_dir / "comparison.json").read_text())
                    cached.add(row.id)
                    continue
                except (OSError, ValueError):
                    pass
            jobs.append({"id": row.id, "key": key, "video": str(row.video), "rec_dir": str(rec_dir),
                         "summary": t["summary"], "meta": {**(t.get("meta") or {}), **row.meta},
                         "series": series_of.get(row.id), "fit_path": str(fit_path), "settings": settings.to_dict()})
        for job, res in _map_with_progress(executor, _compare_job, jobs, "simulate", quiet):
            if res.ok:
                comparisons[job["id"]] = res.value
            else:
                errors[job["id"]] = f"simulate: {res.error}"
    for rid, c in comparisons.items():
        for w in c.get("warnings", []):
            warnings.append({"id": rid, "stage": w.get("stage", "bridge"), "message": w.get("message", "")})

    # table ----------------------------------------------------------------------
    table = experiments_table(rows, tracked, comparisons, errors, cached, series_of)
    write_text(out / "experiments.csv", table.to_csv(index=False, float_format="%.8g"))
    wdf = pd.DataFrame(warnings, columns=["id", "stage", "message"])
    write_text(out / "warnings.csv", wdf.to_csv(index=False))
    result = RunResult(out=out, experiments=table, fit=fit, warnings=warnings,
                       n_failed=int((table["status"] != "ok").sum()), n_cached=len(cached))

    if sweep == "auto":
        sweep = auto_sweep(table, comparisons, settings, sweep_points)
        if sweep is None:
            warnings.append({"id": "", "stage": "sweep", "message": "no simulated recording to centre a sweep on"})
    if sweep is not None:
        from pipeline.bridge.sweep import run_sweep
        try:
            run_sweep(out=out / "sweep", executor=executor, quiet=quiet, experiments=table, **sweep)
        except PipelineError as exc:
            warnings.append({"id": "", "stage": "sweep", "message": str(exc)})
    result.wall_time_s = time.perf_counter() - t0
    if report:
        from pipeline.report import write_report
        write_report(out, title=f"Run of {Path(manifest).name}", wall_time_s=result.wall_time_s)
    return result


def experiments_table(rows: list[ManifestRow], tracked: dict, comparisons: dict, errors: dict,
                      cached: set, series_of: dict | None = None) -> pd.DataFrame:
    """One row per manifest row, contracts.md columns first."""
    out = []
    series_of = series_of or {}
    for row in rows:
        s = (tracked.get(row.id) or {}).get("summary", {})
        c = comparisons.get(row.id, {})
        r: dict[str, Any] = {k: None for k in EXPERIMENT_COLUMNS + EXTRA_COLUMNS}
        r["id"] = row.id
        r["drop_radius_mm"] = s.get("drop_radius_mm")
        r["impact_velocity_m_s"] = s.get("impact_velocity_m_s")
        r["weber"] = s.get("weber")
        r["spreading_measured_mm"] = s.get("spreading_max_mm")
        r["final_state_observed"] = s.get("final_state")
        r["impact_position_mm"] = s.get("impact_position_mm")
        for k in ("spreading_predicted_mm", "spreading_predicted_stderr_mm", "spreading_prediction_sigma_mm",
                  "encapsulation_predicted", "final_state_observed_sim_rule",
                  "final_state_predicted", "shape_error",
                  "final_state_delta_minus", "final_state_delta_plus", "prediction_robust", "numerical_error",
                  "numerical_error_coarse", "sim_wall_time_s", "l_ec_mm", "tau_ms", "length_over_l_ec",
                  "area_over_l_ec2", "spreading_predicted_over_l_ec", "spreading_measured_over_l_ec", "series"):
            if k in c:
                r[k] = c[k]
        # the tracker's encapsulation (the shared measure, pipeline.geometry, on the tracked final frames);
        # the bridge's evaluation of it with the wet zone pinned at maximal spreading beside it
        r["encapsulation_observed"] = s.get("encapsulation")
        r["encapsulation_observed_sim_rule"] = c.get("encapsulation_observed_sim_rule")
        if r["series"] is None:
            r["series"] = series_of.get(row.id, row.series)
        r["status"] = errors.get(row.id, "ok" if c else "not run")
        r["cached"] = row.id in cached
        out.append(r)
    df = pd.DataFrame(out, columns=list(EXPERIMENT_COLUMNS + EXTRA_COLUMNS))
    df["status"] = df["status"].astype(str).str.replace("\n", " ", regex=False)
    return df


def auto_sweep(table: pd.DataFrame, comparisons: dict, settings: BridgeSettings, n: int = 8) -> dict | None:
    """Sweep parameters centred on the run: median A / l_ec^2, G, duration; the recordings' L / l_ec range."""
    comps = [c for c in comparisons.values() if c and c.get("scene")]
    if not comps or n < 1:
        return None
    area = float(np.median([c["scene"]["drop"]["area"] for c in comps]))
    lengths = np.array([c["scene"]["strip"]["length"] for c in comps])
    grav = float(np.median([c["scene"]["forces"].get("gravity", 0.0) for c in comps]))
    dur = float(np.median([c["duration_tau"] for c in comps]))
    deltas = np.array([c["spreading_predicted_over_l_ec"] for c in comps]
                      + [c["spreading_measured_over_l_ec"] for c in comps
                         if c.get("spreading_measured_over_l_ec") is not None])
    lmin = float(lengths.min())
    lo = max(0.3, 0.7 * float(deltas.min()))
    hi = min(0.95 * lmin, 1.3 * float(deltas.max()))
    if not hi > lo:
        return None
    lspan = (np.linspace(lengths.min(), lengths.max(), 3) if np.ptp(lengths) > 0.05 * lmin
             else np.array([float(np.median(lengths))]))
    return {"spreading": np.linspace(lo, hi, int(n)), "length": lspan, "area": area, "gravity": grav,
            "support": settings.support, "drag": float(np.median([c["scene"]["forces"]["drag"] for c in comps])),
            "duration": dur, "segments": settings.segments}
