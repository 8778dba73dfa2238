"""``pipeline bench sim [--quick] [--peer] [--out DIR]``: speed and accuracy of the simulator.

Two scenes at several resolutions, each with run time, steps and error
against the finest run; plus a baseline measured in the same run: the same
discretisation stepped by a fixed-step explicit constrained scheme
(RATTLE velocity Verlet, step set by stability, dt = 0.5 ds^2).

* Figure-5 scene (A = 1.5, L = 4.6, Delta = 4, drag 1.04, 8.4 tau, default
  tolerance); error = max node distance of the final shape to the finest run
  at the same arc lengths.
* Heavy cantilever (beta = 10, drag 5) from flat to rest; error = tip
  distance to physics.md's static value (and to the finest run).

Writes ``reports/bench/sim.md`` and ``reports/bench/sim.csv``.  With
``--peer`` it also runs :func:`pipeline.bench.peer.run` (PyElastica
comparison) into the same folder.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from numba import njit

from pipeline.outputs import write_text
from pipeline.sim import drop as dropmod
from pipeline.sim import rod
from pipeline.sim.banded import solve_banded_pivot
from pipeline.sim.integrator import U, assemble_projection, constraint_error

W10, U10 = 0.70020, -0.34365


# ------------------------------------------------------------------ explicit baseline (RATTLE)

@njit(cache=True)
def _forces(q, v, m, ds, clamp_left, drag, gravity, has_cap, S1, S2, A, out):
    out[:, :] = 0.0
    rod._add_grad(q, ds, 1.0, clamp_left, False, -1.0, out)
    if has_cap:
        dropmod._add_gradient(q, ds, S1, S2, A, -1.0, out)
    for k in range(q.shape[0]):
        out[k, 0] -= drag * m[k] * v[k, 0]
        out[k, 1] -= drag * m[k] * v[k, 1] + gravity * m[k]


@njit(cache=True)
def _project_q(q, m, ds, fixed, ab, R):
    n = q.shape[0]
    zero = np.zeros_like(q)
    for _ in range(30):
        if constraint_error(q, ds) < 1e-13:
            return True
        assemble_projection(q, zero, m, ds, fixed, ab, R)
        for i in range(n - 1):
            ex = q[i + 1, 0] - q[i, 0]
            ez = q[i + 1, 1] - q[i, 1]
            R[3 * i + 2] = -0.5 * (ex * ex + ez * ez - ds * ds) / ds
        d = solve_banded_pivot(ab, U, R)
        for k in range(n):
            q[k, 0] += d[3 * k]
            q[k, 1] += d[3 * k + 1]
    return constraint_error(q, ds) < 1e-10


@njit(cache=True)
def _project_v(q, v, m, ds, fixed, ab, R):
    assemble_projection(q, v, m, ds, fixed, ab, R)
    w = solve_banded_pivot(ab, U, R)
    for k in range(q.shape[0]):
        v[k, 0] = w[3 * k]
        v[k, 1] = w[3 * k + 1]


@njit(cache=True)
def rattle(q, v, m, ds, clamp_left, drag, gravity, has_cap, S1, S2, A, h, nsteps, fixed):
    """Fixed-step RATTLE (velocity Verlet with position and velocity projections)."""
    n = q.shape[0]
    ab = np.zeros((2 * U + 1, 3 * n))
    R = np.zeros(3 * n)
    F = np.zeros_like(q)
    _forces(q, v, m, ds, clamp_left, drag, gravity, has_cap, S1, S2, A, F)
    for _ in range(nsteps):
        q_old = q.copy()
        for k in range(n):
            if fixed[k, 0]:
                continue
            for c in range(2):
                v[k, c] += 0.5 * h * F[k, c] / m[k]
                q[k, c] += h * v[k, c]
        if not _project_q(q, m, ds, fixed, ab, R):
            return False
        for k in range(n):
            for c in range(2):
                v[k, c] = (q[k, c] - q_old[k, c]) / h
        _forces(q, v, m, ds, clamp_left, drag, gravity, has_cap, S1, S2, A, F)
        for k in range(n):
            if fixed[k, 0]:
                continue
            for c in range(2):
                v[k, c] += 0.5 * h * F[k, c] / m[k]
        _project_v(q, v, m, ds, fixed, ab, R)
        for k in range(n):
            if not (np.isfinite(q[k, 0]) and np.isfinite(q[k, 1])):
                return False
    return True


def run_baseline(scene, C: float):
    """Run the scene with RATTLE at dt = C ds^2; returns (final q, wall, steps, ok)."""
    from pipeline.sim.forces import lumped_masses
    st = scene.strip
    ds = st.ds
    m = lumped_masses(st.segments, ds)
    q = scene.x0()
    v = scene.v0()
    fixed = np.zeros((st.segments + 1, 2), bool)
    if st.left == "clamped":
        fixed[0] = True
    has_cap = scene.drop is not None
    S1, S2 = scene.wet_zone() if has_cap else (0.0, 0.0)
    A = scene.drop.area if has_cap else 0.0
    h = C * ds * ds
    nsteps = int(math.ceil(scene.run.duration / h))
    h = scene.run.duration / nsteps
    t0 = time.perf_counter()
    ok = rattle(q, v, m, ds, st.left == "clamped", scene.forces.drag, scene.forces.gravity, has_cap, S1, S2, A,
                h, nsteps, fixed)
    return q, time.perf_counter() - t0, nsteps, bool(ok and np.all(np.isfinite(q)))


# ------------------------------------------------------------------ scenes

def fig5_scene(N: int, tol: float | None = None):
    from pipeline.sim import Drop, Forces, Run, Scene, Strip
    run = Run(duration=8.4) if tol is None else Run(duration=8.4, tolerance=tol)
    return Scene(strip=Strip(4.6, N), drop=Drop(1.5, 4.0), forces=Forces(drag=1.04), run=run, name=f"fig5-N{N}")


def cantilever_scene(N: int, tol: float | None = None, duration: float = 5.0):
    from pipeline.sim import Forces, Run, Scene, Strip
    run = Run(duration=duration) if tol is None else Run(duration=duration, tolerance=tol)
    return Scene(strip=Strip(1.0, N, left="clamped"), forces=Forces(gravity=10.0, drag=5.0), run=run,
                 name=f"cantilever-N{N}")


def _shape_error(q, q_ref):
    """Max node distance at the arc lengths of q (q_ref finer by an integer factor)."""
    n, nr = q.shape[0] - 1, q_ref.shape[0] - 1
    step = nr // n
    return float(np.max(np.hypot(*(q - q_ref[::step]).T)))


def main(argv=None) -> int:
    from pipeline.sim import simulate

    p = argparse.ArgumentParser(prog="pipeline bench sim", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer resolutions")
    p.add_argument("--peer", action="store_true", help="also run the PyElastica comparison (bench.peer)")
    p.add_argument("--out", default="reports/bench", help="output folder (default reports/bench)")
    p.add_argument("--repeat", type=int, default=3, help="timed repetitions (best is kept)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []

    def timed(scene):
        best, res = math.inf, None
        for _ in range(max(1, args.repeat)):
            r = simulate(scene)
            if r.wall_time_s < best:
                best, res = r.wall_time_s, r
        return res, best

    # warm-up: compile every kernel before timing
    simulate(fig5_scene(10).replace(run=fig5_scene(10).run.__class__(duration=0.05, n_output=2)))
    simulate(cantilever_scene(10, duration=0.05))
    run_baseline(fig5_scene(10).replace(run=fig5_scene(10).run.__class__(duration=0.01, n_output=2)), 0.25)

    Ns = (25, 50, 100, 200) if args.quick else (25, 50, 100, 200, 400)
    # ---- figure 5
    fig = {}
    for N in Ns:
        r, wall = timed(fig5_scene(N))
        fig[N] = (r, wall)
    ref = fig[max(Ns)][0].x[-1]
    for N in Ns:
        r, wall = fig[N]
        rows.append(dict(scene="fig5", solver="implicit-midpoint (adaptive)", segments=N,
                         tolerance=r.scene.run.tolerance, steps=r.steps, rejected=r.rejected_steps,
                         wall_s=wall, error=_shape_error(r.x[-1], ref), error_to="finest run (N=%d)" % max(Ns),
                         final_state=r.final_state, encapsulation=r.encapsulation))
    # tolerance sweep at N = 100
    for tol in (1e-3, 1e-5, 1e-6):
        r, wall = timed(fig5_scene(100, tol))
        rows.append(dict(scene="fig5", solver="implicit-midpoint (adaptive)", segments=100, tolerance=tol,
                         steps=r.steps, rejected=r.rejected_steps, wall_s=wall,
                         error=_shape_error(r.x[-1], ref), error_to="finest run (N=%d)" % max(Ns),
                         final_state=r.final_state, encapsulation=r.encapsulation))
    # baseline: explicit RATTLE at the stability limit
    for N in ((25, 50) if args.quick else (25, 50, 100)):
        C = 0.5
        q, wall, steps, ok = run_baseline(fig5_scene(N), C)
        rows.append(dict(scene="fig5", solver=f"baseline explicit RATTLE dt={C}ds^2", segments=N, tolerance=None,
                         steps=steps, rejected=0, wall_s=wall,
                         error=_shape_error(q, ref) if ok else math.nan, error_to="finest run (N=%d)" % max(Ns),
                         final_state="", encapsulation=math.nan))
    # ---- heavy cantilever
    cant = {}
    for N in Ns:
        r, wall = timed(cantilever_scene(N))
        cant[N] = (r, wall)
    tref = cant[max(Ns)][0].x[-1, -1]
    for N in Ns:
        r, wall = cant[N]
        tip = r.x[-1, -1]
        rows.append(dict(scene="cantilever", solver="implicit-midpoint (adaptive)", segments=N,
                         tolerance=r.scene.run.tolerance, steps=r.steps, rejected=r.rejected_steps, wall_s=wall,
                         error=float(math.hypot(tip[0] - 1 - U10, tip[1] + W10)), error_to="physics.md table",
                         final_state="", encapsulation=math.nan))
        rows.append(dict(scene="cantilever", solver="implicit-midpoint (adaptive)", segments=N,
                         tolerance=r.scene.run.tolerance, steps=r.steps, rejected=r.rejected_steps, wall_s=wall,
                         error=float(np.hypot(*(tip - tref))), error_to="finest run (N=%d)" % max(Ns),
                         final_state="", encapsulation=math.nan))
    for N in ((25, 50) if args.quick else (25, 50, 100)):
        C = 0.5
        q, wall, steps, ok = run_baseline(cantilever_scene(N), C)
        tip = q[-1]
        rows.append(dict(scene="cantilever", solver=f"baseline explicit RATTLE dt={C}ds^2", segments=N,
                         tolerance=None, steps=steps, rejected=0, wall_s=wall,
                         error=float(math.hypot(tip[0] - 1 - U10, tip[1] + W10)) if ok else math.nan,
                         error_to="physics.md table", final_state="", encapsulation=math.nan))

    import pandas as pd
    df = pd.DataFrame(rows)
    df.to_csv(out / "sim.csv", index=False)
    f100 = df[(df.scene == "fig5") & (df.segments == 100) & df.solver.str.startswith("implicit")].iloc[0]
    c100 = df[(df.scene == "cantilever") & (df.segments == 100) & (df.error_to == "physics.md table")].iloc[0]
    lines = ["# Simulator benchmark (`pipeline bench sim`)", "",
             f"Best of {args.repeat} runs, compiled kernels warmed up first. Machine shared by other jobs: "
             "wall times are upper bounds.", "",
             "## Targets", "",
             "| target | measured | met |", "|---|---|---|",
             f"| figure-5 scene, N=100, 8.4 tau, default tolerance: < 1 s | {f100.wall_s:.3f} s "
             f"({int(f100.steps)} steps) | {'yes' if f100.wall_s < 1 else 'no'} |",
             f"| heavy cantilever flat to rest, N=100, tip error < 1e-4 L: < 0.5 s | {c100.wall_s:.3f} s, "
             f"tip error {c100.error:.2e} | {'yes' if (c100.wall_s < 0.5 and c100.error < 1e-4) else 'no'} |",
             "", "## All runs", "", _markdown(df), "",
             "Runs use the default tolerance (1e-4) and 201 output times unless the tolerance column says "
             "otherwise. Baseline: the same discretisation stepped explicitly (RATTLE, velocity Verlet with "
             "exact position and velocity projections) at dt = 0.5 ds^2, the largest step that leaves the "
             "result unchanged (0.7 ds^2 is visibly unstable); its steps grow like N^2 while the adaptive "
             "implicit scheme's steps stay set by accuracy."]
    if args.peer:
        from pipeline.bench import peer
        info = peer.run(out)
        if isinstance(info, dict) and info.get("markdown"):
            lines += ["", info["markdown"]]
    write_text(out / "sim.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def _markdown(df) -> str:
    def fmt(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.4g}"
        return "" if v is None else str(v)
    head = "| " + " | ".join(df.columns) + " |"
    sep = "|" + "---|" * len(df.columns)
    body = ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, sep] + body)
