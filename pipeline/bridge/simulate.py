"""One recording: scene from the tracked data, simulations, comparison.

Runs, all with the same scene except as noted (docs/bridge.md):

* ``nominal``: Delta predicted from the measured U, ``segments``;
* ``minus`` / ``plus``: Delta -+ k sigma(Delta), sigma = sqrt(stderr^2 + scatter^2) (sensitivity);
* ``coarse`` / ``fine``: ``segments // 2`` and ``2 * segments`` (numerical error).
"""

from __future__ import annotations

import math
import warnings as pywarnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.bridge.compare import nearest_index, shape_error
from pipeline.bridge.model import StripModel
from pipeline.bridge.scene import BridgeSettings, drop_area_mm2, scene_dict
from pipeline.errors import MeasurementError, SimulationError
from pipeline.outputs import atomic_output_dir, write_json

#: how many time-matched overlays a comparison stores
N_OVERLAYS = 4


_WARM = {"done": False}


def warm_up() -> None:
    """Run one tiny scene per process so that compilation does not count in the timed runs."""
    if _WARM["done"]:
        return
    from pipeline.bridge.simapi import Scene, simulate
    simulate(Scene.from_dict({"strip": {"length": 4.0, "segments": 8}, "drop": {"area": 1.0, "spreading": 2.0},
                              "forces": {"drag": 1.0, "gravity": 0.01, "support": True},
                              "run": {"duration": 0.05, "n_output": 2}}, name="warm-up"), progress=False)
    _WARM["done"] = True


def run_scene(scene: dict, source: str):
    """Build and simulate a scene dict (contracts.md layout). Returns the SimResult."""
    from pipeline.bridge.simapi import Scene, simulate
    sc = Scene.from_dict(scene, name=source)
    warm_up()
    return simulate(sc, progress=False)


def predicted_delta(fit_path: str, radius_mm: float, velocity_m_s: float, series: str | None,
                    model: StripModel) -> tuple[float, float, float, list[str]]:
    """Delta [mm], its standard error [mm], the law's residual scatter [mm] and the law's warnings."""
    from pipeline.fit import load_fit
    law = load_fit(fit_path)
    d = law.to_dict()
    names = set((d.get("delta0_mm") or {}).keys())
    kw: dict[str, Any] = {"liquid_density_kg_m3": model.liquid_density_kg_m3,
                          "surface_tension_n_m": model.surface_tension_n_m}
    if series is not None and series in names:
        kw["series"] = series
    delta, err, warns = law.predict_spreading(radius_mm, velocity_m_s, **kw)
    err = float(err) if err is not None and math.isfinite(err) else float("nan")
    scatter = d.get("residual_rms_mm")
    scatter = float(scatter) if isinstance(scatter, (int, float)) and math.isfinite(scatter) else 0.0
    return float(delta), err, scatter, list(warns or [])


def _final_mm(res, lec_mm: float) -> np.ndarray:
    return np.asarray(res.x[-1], dtype=float) * lec_mm


def observed_encapsulation(cl: pd.DataFrame, frames: pd.DataFrame, frame: int, radius_mm: float,
                           settings: BridgeSettings, lec_mm: float, warn: list,
                           wet_frame: int | None = None) -> tuple[float | None, str | None]:
    """The simulator's encapsulation measure and open/encapsulated rule applied to a tracked frame.

    Uses the tracked centreline of ``frame`` (in l_ec), the wet zone tracked at
    maximal spreading (``wet_frame``; pinned there, as in the simulation; None:
    the last tracked contact lines) and the liquid area of the scene.  Returns
    (encapsulation, state), or (None, None) with a warning when it cannot be evaluated.
    """
    from pipeline.sim import classify, encapsulation
    try:
        c = cl[cl["frame"] == frame].sort_values("s_mm")
        q = c[["x_mm", "z_mm"]].to_numpy(float) / lec_mm
        sel = frames["frame"] == wet_frame if wet_frame is not None else frames["frame"] <= frame
        f = frames[sel][["contact_left_mm", "contact_right_mm"]].apply(pd.to_numeric, errors="coerce").dropna()
        if f.empty:
            raise MeasurementError("no tracked contact lines")
        s1, s2 = (float(v) / lec_mm for v in f.iloc[-1])
        L = float(c["s_mm"].iloc[-1]) / lec_mm
        s1, s2 = max(s1, 0.0), min(s2, L)
        area = drop_area_mm2(radius_mm, settings.area_rule) / lec_mm ** 2
        e = float(encapsulation(q, s1, s2, area))
        return e, classify(e)
    except (MeasurementError, ValueError, FloatingPointError, IndexError) as exc:
        warn.append({"stage": "bridge", "message": f"the simulator's encapsulation rule could not be applied to "
                     f"the tracked frame {frame}: {exc}"})
        return None, None


def compare_recording(job: dict) -> dict:
    """Simulate one tracked recording and compare; writes its outputs (worker side).

    Parameters
    ----------
    job : dict
        ``id``, ``key``, ``rec_dir``, ``summary`` (track summary.json),
        ``meta`` (metadata keys), ``series``, ``fit_path``, ``settings``
        (BridgeSettings as a dict), ``video``.

    Returns
    -------
    dict
        The content of ``comparison.json``.
    """
    rid = job["id"]
    rec_dir = Path(job["rec_dir"])
    settings = BridgeSettings(**job["settings"])
    model = StripModel.from_meta(job["meta"], source=rid)
    s = job["summary"]
    warn: list[dict] = []
    for k in ("drop_radius_mm", "impact_velocity_m_s", "impact_time_s"):
        v = s.get(k)
        if v is None or not math.isfinite(float(v)):
            raise MeasurementError(f"the tracker gave no {k}", source=rid)
    radius, speed, t_imp = float(s["drop_radius_mm"]), float(s["impact_velocity_m_s"]), float(s["impact_time_s"])
    lec, tau, length_mm = model.l_ec_mm, model.tau, model.length_m * 1e3

    frames = pd.read_csv(rec_dir / "track" / "frames.csv")
    cl = pd.read_csv(rec_dir / "track" / "centerline.csv")
    if cl.empty:
        raise MeasurementError("the tracker gave no centreline", source=rid)

    with pywarnings.catch_warnings(record=True) as caught:
        pywarnings.simplefilter("always")
        delta, err_law, scatter, law_warn = predicted_delta(job["fit_path"], radius, speed, job.get("series"),
                                                            model)
        # uncertainty of one new drop's Delta: the law's standard error and the scatter about the law
        err = math.sqrt(err_law ** 2 + scatter ** 2) if math.isfinite(err_law) else float("nan")
        warn += [{"stage": "fit", "message": w} for w in law_warn]
        t_last = float(frames["time_s"].max())
        if settings.duration_tau is not None:
            duration = settings.duration_tau
        else:
            duration = (t_last - t_imp) / tau
            if not settings.min_duration_tau <= duration <= settings.max_duration_tau:
                clipped = min(max(duration, settings.min_duration_tau), settings.max_duration_tau)
                warn.append({"stage": "bridge", "message": f"recording lasts {duration:.3g} tau after impact; "
                             f"simulated {clipped:.3g} tau"})
                duration = clipped
        center = s.get("impact_position_mm")
        center = float(center) if center is not None else None

        runs: dict[str, tuple[float, int]] = {"nominal": (delta, settings.segments)}
        sens = settings.sensitivity_sigma > 0 and math.isfinite(err) and err > 0
        if settings.sensitivity_sigma > 0 and not sens:
            warn.append({"stage": "bridge", "message": "the predicted spreading has no uncertainty; "
                         "no sensitivity runs"})
        if sens:
            lo = delta - settings.sensitivity_sigma * err
            if lo <= 0:
                warn.append({"stage": "bridge", "message": f"Delta - {settings.sensitivity_sigma:g} sigma "
                             f"= {lo:.3g} mm <= 0; the low sensitivity run uses Delta / 2"})
                lo = delta / 2
            hi = min(delta + settings.sensitivity_sigma * err, 0.98 * length_mm)
            runs["minus"] = (lo, settings.segments)
            runs["plus"] = (hi, settings.segments)
        if settings.numerics:
            runs["coarse"] = (delta, max(8, settings.segments // 2))
            runs["fine"] = (delta, 2 * settings.segments)

        from pipeline.bridge.simapi import write_outputs
        results: dict[str, Any] = {}
        scenes: dict[str, dict] = {}
        with atomic_output_dir(rec_dir / "simulation") as tmp:
            for name, (d_mm, seg) in runs.items():
                scene, sw = scene_dict(model, radius, d_mm, center, duration, settings, segments=seg, source=rid)
                if name == "nominal":
                    warn += [{"stage": "bridge", "message": m} for m in sw]
                scenes[name] = scene
                if name == "nominal":
                    res = run_scene(scene, source=f"{rid} ({name} run)")
                else:
                    try:
                        res = run_scene(scene, source=f"{rid} ({name} run)")
                    except SimulationError as exc:
                        warn.append({"stage": "sim", "message": f"{name} run failed: {exc}"})
                        continue
                results[name] = res
                write_outputs(res, tmp / name)
                write_json(tmp / name / "scene.json", scene)
                for e in (res.events or []):
                    if name == "nominal":
                        warn.append({"stage": "sim", "message": str(e)})
            nominal = results["nominal"]

            # observed vs predicted ------------------------------------------------
            last = int(cl["frame"].max())
            obs_final = cl.loc[cl["frame"] == last, ["x_mm", "z_mm"]].to_numpy(float)
            pred_final = _final_mm(nominal, lec)
            err_shape = shape_error(obs_final, pred_final, length_mm)
            wf = s.get("spreading_max_frame")
            enc_obs, state_obs_rule = observed_encapsulation(cl, frames, last, radius, settings, lec, warn,
                                                             int(wf) if wf is not None else None)

            # time-matched overlays ---------------------------------------------------
            tracked_frames = np.unique(cl["frame"].to_numpy(int))
            ftime = frames.set_index("frame")["time_s"]
            ttrack = np.array([ftime.get(f, np.nan) for f in tracked_frames], dtype=float)
            t_sim = np.asarray(nominal.t, dtype=float)
            t_avail = min(t_sim[-1], (np.nanmax(ttrack) - t_imp) / tau)
            overlays, orows = [], []
            if t_avail > 0:
                for tt in np.linspace(0, t_avail, N_OVERLAYS + 1)[1:]:
                    k = nearest_index(t_sim, tt)
                    j = nearest_index(np.nan_to_num(ttrack, nan=-1e9), t_imp + t_sim[k] * tau)
                    f = int(tracked_frames[j])
                    o = cl.loc[cl["frame"] == f, ["s_mm", "x_mm", "z_mm"]].to_numpy(float)
                    p = np.asarray(nominal.x[k], dtype=float) * lec
                    e = shape_error(o[:, 1:], p, length_mm)
                    overlays.append({"time_tau": float(t_sim[k]), "time_s": float(t_imp + t_sim[k] * tau),
                                     "frame": f, "frame_time_s": float(ttrack[j]), "shape_error": e})
                    for row in o:
                        orows.append(("observed", f, float(t_sim[k]), *row))
                    sp = np.asarray(nominal.s, dtype=float) * lec
                    for si, (x, z) in zip(sp, p):
                        orows.append(("predicted", f, float(t_sim[k]), si, x, z))
            pd.DataFrame(orows, columns=["source", "frame", "time_tau", "s_mm", "x_mm", "z_mm"]).to_csv(
                tmp / "overlays.csv", index=False, float_format="%.6g")
            pd.DataFrame({"s_mm": np.asarray(nominal.s, float) * lec, "x_mm": pred_final[:, 0],
                          "z_mm": pred_final[:, 1]}).to_csv(tmp / "predicted_final_mm.csv", index=False,
                                                            float_format="%.6g")

            # numerical error ---------------------------------------------------------
            numerics = None
            if settings.numerics and "coarse" in results and "fine" in results:
                fine = _final_mm(results["fine"], lec)
                numerics = {
                    "segments": {n: runs[n][1] for n in ("coarse", "nominal", "fine")},
                    "wall_time_s": {n: float(results[n].wall_time_s) for n in ("coarse", "nominal", "fine")},
                    "steps": {n: int(results[n].steps) for n in ("coarse", "nominal", "fine")},
                    "final_state": {n: results[n].final_state for n in ("coarse", "nominal", "fine")},
                    "encapsulation": {n: float(results[n].encapsulation) for n in ("coarse", "nominal", "fine")},
                    "error_nominal": shape_error(pred_final, fine, length_mm),
                    "error_coarse": shape_error(_final_mm(results["coarse"], lec), fine, length_mm),
                }
                if len({numerics["final_state"][n] for n in numerics["final_state"]}) > 1:
                    warn.append({"stage": "bridge", "message": "coarse, nominal and fine runs disagree on the final "
                                 f"state ({numerics['final_state']}): the prediction is not converged"})
    for w in caught:
        warn.append({"stage": "python", "message": f"{w.category.__name__}: {w.message}"})

    sensitivity = None
    robust = None
    if sens and "minus" in results and "plus" in results:
        sensitivity = {"sigma": settings.sensitivity_sigma,
                       "spreading_mm": {n: runs[n][0] for n in ("minus", "nominal", "plus")},
                       "final_state": {n: results[n].final_state for n in ("minus", "nominal", "plus")},
                       "encapsulation": {n: float(results[n].encapsulation) for n in ("minus", "nominal", "plus")}}
        robust = len(set(sensitivity["final_state"].values())) == 1
        if not robust:
            warn.append({"stage": "bridge", "message": "the predicted final state flips within Delta +- "
                         f"{settings.sensitivity_sigma:g} sigma ({sensitivity['final_state']})"})
    if state_obs_rule is not None and state_obs_rule != s.get("final_state"):
        warn.append({"stage": "bridge", "message": f"the tracked final frames give {s.get('final_state')}, "
                     f"the tracked final shape with the wet zone held at maximal spreading (as simulated) "
                     f"gives {state_obs_rule} (encapsulation {enc_obs:.3f}): the contact lines moved after "
                     "maximal spreading"})
    area = drop_area_mm2(radius, settings.area_rule)
    measured = s.get("spreading_max_mm")
    comp = {
        "cache_key": job["key"],
        "id": rid,
        "video": job.get("video"),
        "series": job.get("series"),
        "status": "ok",
        "drop_radius_mm": radius,
        "impact_velocity_m_s": speed,
        "weber": model.weber(radius, speed),
        "impact_time_s": t_imp,
        "impact_position_mm": center,
        "spreading_measured_mm": measured,
        "spreading_predicted_mm": delta,
        "spreading_predicted_stderr_mm": err_law,
        "spreading_prediction_sigma_mm": err,
        "spreading_law_scatter_mm": scatter,
        "final_state_observed": s.get("final_state"),
        "final_state_predicted": nominal.final_state,
        "encapsulation_observed": s.get("encapsulation"),
        "encapsulation_observed_sim_rule": enc_obs,
        "final_state_observed_sim_rule": state_obs_rule,
        "encapsulation_predicted": float(nominal.encapsulation),
        "shape_error": err_shape,
        "final_state_delta_minus": sensitivity["final_state"]["minus"] if sensitivity else None,
        "final_state_delta_plus": sensitivity["final_state"]["plus"] if sensitivity else None,
        "prediction_robust": robust,
        "numerical_error": numerics["error_nominal"] if numerics else None,
        "numerical_error_coarse": numerics["error_coarse"] if numerics else None,
        "sim_wall_time_s": float(sum(r.wall_time_s for r in results.values())),
        "l_ec_mm": lec,
        "tau_ms": tau * 1e3,
        "length_over_l_ec": model.length_ec,
        "area_over_l_ec2": area / lec ** 2,
        "spreading_predicted_over_l_ec": delta / lec,
        "spreading_measured_over_l_ec": (float(measured) / lec) if measured is not None else None,
        "duration_tau": duration,
        "time_origin": "t = 0 of the simulation is the tracked impact time",
        "area_rule": settings.area_rule,
        "model": model.to_dict(),
        "scene": scenes["nominal"],
        "sensitivity": sensitivity,
        "numerics": numerics,
        "overlays": overlays,
        "initial_state": "strip flat and at rest on the support, wet zone already spread",
        "warnings": warn,
    }
    write_json(rec_dir / "comparison.json", comp)
    return comp
