"""Work-precision comparison against a peer code (PyElastica, optional extra ``.[bench]``).

Two problems with closed-form or converged references (B = mu = L = 1):

(a) heavy cantilever, clamped at S = 0, uniform weight beta = q L^3 / B = 10,
    settling to rest under mass-proportional damping ``gamma = 2 omega_1``
    (critical for the first mode); error = |x_tip - x_tip_ref| / L with the
    reference from :func:`pipeline.sim.static.cantilever_tip` (Richardson,
    converged to 1e-9);
(b) first free-vibration period of the cantilever, started at rest from the
    first mode shape with tip amplitude 1e-4 L (linear regime); error =
    |T - T_1| / T_1 with T_1 = 2 pi / (beta_1 L)^2, beta_1 L = 1.8751040687.

PyElastica's Cosserat rod (radius r = 0.01 L) is made effectively
inextensible and unshearable by scaling its shear matrix x100; it is
integrated by position Verlet with the largest stable time step, found by
trial on a short run.  The project's own dynamic solver
(:func:`pipeline.sim.simulate`) runs the same problems over resolutions and
tolerances in the same process; the static solver is timed too on (a).

``run(outdir)`` writes ``work_precision.csv`` and ``work_precision.png`` in
``outdir`` and returns a dict with the rows, the speed ratios and a markdown
section (``"markdown"``).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

BETA1 = 1.8751040687
PERIOD1 = 2.0 * math.pi / BETA1 ** 2          # B = mu = L = 1
BETA_HEAVY = 10.0
OMEGA1 = BETA1 ** 2
DAMPING = 2.0 * OMEGA1                         # per unit time, mass proportional
SETTLE_TIME = 5.0                              # exp(-omega_1 t) (1 + omega_1 t) ~ 4e-7
AMPLITUDE = 1e-4
RADIUS = 0.01
SHEAR_SCALE = 100.0
PEER_N_STATIC = (10, 20, 40)
PEER_N_VIB = (10, 20, 40)


def mode1(s: np.ndarray) -> np.ndarray:
    """First cantilever mode shape, normalised to 1 at the tip; s in units of L, shape (n,)."""
    b = BETA1
    sig = (math.cosh(b) + math.cos(b)) / (math.sinh(b) + math.sin(b))
    w = lambda x: np.cosh(b * x) - np.cos(b * x) - sig * (np.sinh(b * x) - np.sin(b * x))
    return w(s) / w(1.0)


def static_reference() -> np.ndarray:
    """Converged tip position (x, z) of the heavy cantilever (beta = 10), L = 1."""
    from pipeline.sim.static import cantilever_tip
    w, u, _ = cantilever_tip(beta=BETA_HEAVY, segments=1600)
    return np.array([1.0 + u, -w])


# ----------------------------------------------------------------------------- the peer

def _peer_build(n: int, dt: float, problem: str):
    import elastica as ea

    class _Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    area, inertia = math.pi * RADIUS ** 2, math.pi * RADIUS ** 4 / 4
    youngs, density = 1.0 / inertia, 1.0 / area            # B = E I = 1, mu = rho A = 1
    sim = _Sim()
    rod = ea.CosseratRod.straight_rod(n, np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]),
                                      1.0, RADIUS, density, youngs_modulus=youngs, shear_modulus=youngs / 2)
    rod.shear_matrix[:] *= SHEAR_SCALE
    if problem == "vibration":
        s = np.linspace(0.0, 1.0, n + 1)
        z = AMPLITUDE * mode1(s)
        rod.position_collection[2, :] = z
        e = np.diff(rod.position_collection, axis=1)
        t = e / np.linalg.norm(e, axis=0)
        for k in range(1, n):                       # element 0 stays along the clamp
            d3 = t[:, k]
            d1 = np.array([-d3[2], 0.0, d3[0]])
            d2 = np.cross(d3, d1)
            rod.director_collection[:, :, k] = np.vstack((d1, d2, d3))
    sim.append(rod)
    sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
    if problem == "static":
        sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -BETA_HEAVY]))
        sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=DAMPING, time_step=dt)
    sim.finalize()
    from elastica.timestepper.symplectic_steppers import PositionVerlet
    return sim, rod, PositionVerlet()


def _peer_stable_dt(n: int, problem: str, t_probe: float = 0.03) -> float:
    """Largest time step (on a 1.15 ladder) that keeps a short run bounded."""
    area, inertia = math.pi * RADIUS ** 2, math.pi * RADIUS ** 4 / 4
    # shear-rotation mode: omega^2 = k G A / (rho I); Verlet needs dt < 2 / omega
    omega = math.sqrt(SHEAR_SCALE * 0.5 * area / inertia * area / inertia)
    dt = 3.0 / omega
    for _ in range(20):
        sim, rod, st = _peer_build(n, dt, problem)
        t, ok = 0.0, True
        for _ in range(int(t_probe / dt)):
            t = st.step(sim, t, dt)
        p = rod.position_collection
        ok = bool(np.all(np.isfinite(p)) and np.max(np.abs(p[2])) < 2.0 and abs(p[0, -1] - 1.0) < 1.0
                  and np.max(np.abs(rod.velocity_collection)) < 1e3)
        if ok:
            return dt * 0.95
        dt /= 1.15
    raise RuntimeError(f"no stable time step found for PyElastica at n = {n}")


def peer_static(n: int) -> dict:
    dt = _peer_stable_dt(n, "static")
    sim, rod, st = _peer_build(n, dt, "static")
    steps = int(math.ceil(SETTLE_TIME / dt))
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        t = st.step(sim, t, dt)
    wall = time.perf_counter() - t0
    tip = rod.position_collection[[0, 2], -1]
    return dict(tip=tip, wall=wall, steps=steps, dt=dt)


def peer_vibration(n: int) -> dict:
    dt = _peer_stable_dt(n, "vibration")
    sim, rod, st = _peer_build(n, dt, "vibration")
    t, prev = 0.0, float(rod.position_collection[2, -1])
    crossings = []
    t0 = time.perf_counter()
    steps = 0
    while len(crossings) < 3 and t < 3 * PERIOD1:
        t = st.step(sim, t, dt)
        steps += 1
        z = float(rod.position_collection[2, -1])
        if (prev > 0) != (z > 0):
            crossings.append(t - dt * z / (z - prev))
        prev = z
    wall = time.perf_counter() - t0
    period = crossings[2] - crossings[0] if len(crossings) == 3 else math.nan
    return dict(period=period, wall=wall, steps=steps, dt=dt)


# ----------------------------------------------------------------------------- the project

def _project_scene(n: int, tol: float, problem: str, duration: float):
    from pipeline.sim.scene import Scene
    d = {"strip": {"length": 1.0, "segments": int(n), "left": "clamped", "right": "free"},
         "forces": {"gravity": BETA_HEAVY if problem == "static" else 0.0, "support": False,
                    "drag": DAMPING if problem == "static" else 0.0},
         "run": {"duration": float(duration), "tolerance": float(tol)}}
    scene = Scene.from_dict(d)
    if problem == "vibration":
        s = np.linspace(0.0, 1.0, n + 1)
        z = AMPLITUDE * mode1(s)
        # exactly inextensible placement of the mode shape (segment angles from the slopes)
        th = np.arctan(np.diff(z) / np.diff(s))
        x0 = np.zeros((n + 1, 2))
        x0[1:, 0] = np.cumsum(np.cos(th)) / n
        x0[1:, 1] = np.cumsum(np.sin(th)) / n
        scene = _with_initial_shape(scene, x0)
    return scene


def _with_initial_shape(scene, x0: np.ndarray):
    return scene.replace(initial_x=x0)


def project_static(n: int, tol: float) -> dict:
    from pipeline.sim.simulate import simulate
    scene = _project_scene(n, tol, "static", SETTLE_TIME)
    t0 = time.perf_counter()
    res = simulate(scene)
    wall = time.perf_counter() - t0
    return dict(tip=np.asarray(res.x[-1, -1]), wall=wall, steps=int(res.steps))


def project_vibration(n: int, tol: float) -> dict:
    from pipeline.sim.simulate import simulate
    scene = _project_scene(n, tol, "vibration", 1.3 * PERIOD1)
    t0 = time.perf_counter()
    res = simulate(scene)
    wall = time.perf_counter() - t0
    z = np.asarray(res.x)[:, -1, 1]
    t = np.asarray(res.t)
    cr = []
    for k in range(1, len(z)):
        if (z[k - 1] > 0) != (z[k] > 0):
            # cubic interpolation through four outputs around the crossing
            lo, hi = max(0, k - 2), min(len(z), k + 2)
            c = np.polyfit(t[lo:hi] - t[k], z[lo:hi], min(3, hi - lo - 1))
            roots = np.roots(c)
            roots = roots[np.isreal(roots)].real + t[k]
            roots = roots[(roots >= t[k - 1]) & (roots <= t[k])]
            cr.append(float(roots[0]) if roots.size else float(t[k] - (t[k] - t[k - 1]) * z[k] / (z[k] - z[k - 1])))
    period = cr[2] - cr[0] if len(cr) >= 3 else math.nan
    return dict(period=period, wall=wall, steps=int(res.steps))


def project_static_solver(n: int) -> dict:
    from pipeline.sim.static import StaticProblem, solve_static
    p = StaticProblem(length=1.0, segments=n, weight=BETA_HEAVY)
    solve_static(p)                                 # warm
    reps = 5
    t0 = time.perf_counter()
    for _ in range(reps):
        r = solve_static(p)
    return dict(tip=r.tip.copy(), wall=(time.perf_counter() - t0) / reps, steps=r.iterations)


# ----------------------------------------------------------------------------- orchestration

def _error(problem: str, value, ref_tip: np.ndarray) -> float:
    if problem == "static":
        return float(np.hypot(*(np.asarray(value) - ref_tip)))
    return abs(float(value) - PERIOD1) / PERIOD1


def _ratio(rows: list[dict], problem: str, project_solver: str) -> dict:
    """Speed ratio peer / project at equal or better error, for each peer point."""
    peer = [r for r in rows if r["problem"] == problem and r["solver"] == "pyelastica" and np.isfinite(r["error"])]
    mine = [r for r in rows if r["problem"] == problem and r["solver"] == project_solver and np.isfinite(r["error"])]
    out = []
    for p in peer:
        ok = [m for m in mine if m["error"] <= p["error"]]
        if ok:
            best = min(ok, key=lambda m: m["wall_s"])
            out.append(dict(peer_n=p["segments"], peer_error=p["error"], peer_wall_s=p["wall_s"],
                            project_n=best["segments"], project_tol=best["tolerance"],
                            project_error=best["error"], project_wall_s=best["wall_s"],
                            ratio=p["wall_s"] / best["wall_s"]))
        else:
            out.append(dict(peer_n=p["segments"], peer_error=p["error"], peer_wall_s=p["wall_s"], ratio=None))
    finite = [o["ratio"] for o in out if o["ratio"] is not None]
    best_mine = min((m["error"] for m in mine), default=math.nan)
    best_peer = min((p["error"] for p in peer), default=math.nan)
    return dict(points=out, min_ratio=min(finite) if finite else None, best_project_error=best_mine,
                best_peer_error=best_peer, all_peer_points_matched=bool(out) and len(finite) == len(out))


#: the project's runs: per problem, groups of (resolutions, tolerances); the tolerance is the
#: integrator's (absolute, positions in L) -- the vibration amplitude is 1e-4 L, so it needs smaller ones
PROJECT_RUNS = {"static": [((10, 20, 40, 80, 160, 320), (1e-3, 1e-4, 1e-6))],
                "vibration": [((10, 20, 40, 80, 160), (1e-6, 1e-8)), ((160, 320, 640), (1e-10,)), ((320, 640), (1e-12,))]}


def run(outdir, peer_static_n=PEER_N_STATIC, peer_vib_n=PEER_N_VIB, project_runs=None, log=print) -> dict:
    """Run the work-precision comparison; write ``work_precision.csv``/``.png`` in ``outdir``.

    Returns
    -------
    dict
        ``rows`` (list of dicts: problem, solver, segments, tolerance, dt,
        steps, wall_s, error), ``ratios`` per problem, ``notes`` (list of
        str) and ``markdown`` (a report section).
    """
    import pandas as pd
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    rows, notes = [], []
    ref_tip = static_reference()

    def add(problem, solver, n, tol, dt, steps, wall, err):
        rows.append(dict(problem=problem, solver=solver, segments=n, tolerance=tol, dt=dt, steps=steps,
                         wall_s=wall, error=err))
        log(f"  {problem:9s} {solver:14s} N={n:4d} tol={tol!s:7s} dt={dt!s:10.10s} steps={steps:8d} "
            f"wall={wall:9.4f}s error={err:.3e}")

    # the project's static solver (no time stepping) on (a)
    for n in (10, 20, 40, 80, 160, 320, 640, 1280):
        r = project_static_solver(n)
        add("static", "project-static", n, None, None, r["steps"], r["wall"],
            float(np.hypot(*(r["tip"] - ref_tip))))
    for n in (100, 400):                              # + Richardson of N and 2N
        from pipeline.sim.static import cantilever_tip
        t0 = time.perf_counter()
        w, u, _ = cantilever_tip(beta=BETA_HEAVY, segments=n)
        add("static", "project-static+richardson", 2 * n, None, None, 0, time.perf_counter() - t0,
            float(np.hypot(1.0 + u - ref_tip[0], -w - ref_tip[1])))
    # the peer
    try:
        import elastica  # noqa: F401
        have_peer = True
    except ImportError:
        have_peer = False
        notes.append("PyElastica is not installed (pip install '.[bench]'); peer rows missing")
    if have_peer:
        for n in peer_static_n:
            r = peer_static(n)
            add("static", "pyelastica", n, None, r["dt"], r["steps"], r["wall"],
                float(np.hypot(*(r["tip"] - ref_tip))))
        for n in peer_vib_n:
            r = peer_vibration(n)
            add("vibration", "pyelastica", n, None, r["dt"], r["steps"], r["wall"],
                abs(r["period"] - PERIOD1) / PERIOD1)
    # the project's dynamic solver
    try:
        from pipeline.sim.simulate import simulate  # noqa: F401
        have_sim = True
    except ImportError as exc:
        have_sim = False
        notes.append(f"pipeline.sim.simulate not importable ({exc}); project dynamic rows missing")
    if have_sim:
        from pipeline.sim.static import richardson
        for problem, fn in (("static", project_static), ("vibration", project_vibration)):
            fn(10, 1e-3)                                   # warm up (compiled kernels), not timed
            for project_n, project_tol in (project_runs or PROJECT_RUNS)[problem]:
                for tol in project_tol:
                    vals = {}
                    for n in project_n:
                        try:
                            r = fn(n, tol)
                        except Exception as exc:           # recorded, not hidden
                            notes.append(f"project {problem} N={n} tol={tol}: {type(exc).__name__}: {exc}")
                            continue
                        v = r["tip"] if problem == "static" else r["period"]
                        vals[n] = (v, r["wall"], r["steps"])
                        add(problem, "project", n, tol, None, r["steps"], r["wall"], _error(problem, v, ref_tip))
                    # the scheme is second order in ds: Richardson on consecutive resolutions (cost: both runs)
                    for n in project_n:
                        if n in vals and 2 * n in vals:
                            v = richardson(vals[n][0], vals[2 * n][0])
                            add(problem, "project+richardson", 2 * n, tol, None, vals[n][2] + vals[2 * n][2],
                                vals[n][1] + vals[2 * n][1], _error(problem, v, ref_tip))
    df = pd.DataFrame(rows)
    df.to_csv(outdir / "work_precision.csv", index=False)
    ratios = {"static": _ratio(rows, "static", "project"), "vibration": _ratio(rows, "vibration", "project"),
              "static (project + Richardson)": _ratio(rows, "static", "project+richardson"),
              "vibration (project + Richardson)": _ratio(rows, "vibration", "project+richardson"),
              "static (static solver)": _ratio(rows, "static", "project-static"),
              "static (static solver + Richardson)": _ratio(rows, "static", "project-static+richardson")}
    _plot(df, outdir / "work_precision.png")
    md = _markdown(df, ratios, notes, ref_tip)
    return dict(rows=rows, ratios=ratios, notes=notes, markdown=md)


def _plot(df, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    styles = {"pyelastica": ("o-", "PyElastica (Verlet, max stable dt)"), "project": ("s", "project simulate"),
              "project+richardson": ("d", "project simulate + Richardson (N, 2N)"),
              "project-static": ("^-", "project static solver"),
              "project-static+richardson": ("v", "project static solver + Richardson")}
    for ax, problem, title in ((axes[0], "static", "heavy cantilever beta=10 at rest"),
                               (axes[1], "vibration", "first period of the cantilever")):
        sub = df[df.problem == problem]
        for solver, (st, label) in styles.items():
            s = sub[sub.solver == solver]
            if s.empty:
                continue
            if solver in ("project", "project+richardson"):
                for tol, g in s.groupby("tolerance"):
                    ax.loglog(g.wall_s, g.error.clip(lower=1e-16), st + "-", label=f"{label} tol={tol:g}")
            else:
                ax.loglog(s.wall_s, s.error.clip(lower=1e-16), st, label=label)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("error (tip / L)" if problem == "static" else "relative period error")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _markdown(df, ratios, notes, ref_tip) -> str:
    lines = ["## Work precision against PyElastica", "",
             f"Problems (B = mu = L = 1): (a) heavy cantilever beta = {BETA_HEAVY:g} settling under mass-proportional "
             f"damping {DAMPING:.4g} for {SETTLE_TIME:g} time units, error |x_tip - x_ref| with x_ref = "
             f"({ref_tip[0]:.10f}, {ref_tip[1]:.10f}) (static solver, Richardson); (b) first period of the "
             f"cantilever from the mode shape (tip amplitude {AMPLITUDE:g}), error |T - T1| / T1, "
             f"T1 = {PERIOD1:.10f}. PyElastica: radius {RADIUS:g} L, shear matrix x{SHEAR_SCALE:g}, "
             "position Verlet at the largest stable dt.", "",
             "| problem | solver | N | tol | dt | steps | wall (s) | error |", "|---|---|---|---|---|---|---|---|"]
    for r in df.itertuples():
        tol = "" if r.tolerance is None or (isinstance(r.tolerance, float) and math.isnan(r.tolerance)) else f"{r.tolerance:g}"
        dt = "" if r.dt is None or (isinstance(r.dt, float) and math.isnan(r.dt)) else f"{r.dt:.3g}"
        lines.append(f"| {r.problem} | {r.solver} | {r.segments} | {tol} | {dt} | {r.steps} | {r.wall_s:.4g} | "
                     f"{r.error:.3e} |")
    lines += ["", "Speed ratio (PyElastica wall time / fastest project run with equal or smaller error; "
              "Richardson rows: N is the finer run, time and steps of both runs):", ""]
    for name, rr in ratios.items():
        pts = ", ".join(f"N={p['peer_n']}: " + (f"{p['ratio']:.0f}x" if p["ratio"] is not None else "not matched")
                        for p in rr["points"])
        lines.append(f"* {name}: minimum {rr['min_ratio']:.0f}x" if rr["min_ratio"] is not None
                     else f"* {name}: no matched point")
        lines[-1] += f" ({pts}); best error project {rr['best_project_error']:.2e}, peer {rr['best_peer_error']:.2e}"
    if notes:
        lines += ["", "Notes:", ""] + [f"* {n}" for n in notes]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    import argparse
    from pipeline.outputs import write_text
    ap = argparse.ArgumentParser(prog="pipeline bench peer")
    ap.add_argument("--out", default="reports/bench")
    a = ap.parse_args(argv)
    res = run(a.out)
    write_text(Path(a.out) / "work_precision.md", res["markdown"])
    print(res["markdown"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
