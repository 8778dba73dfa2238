"""Equilibria of strip + drop: exact gradient, stability at folds, bistability, agreement with dynamics."""

from __future__ import annotations

import argparse
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import ParameterError
from pipeline.sim.equilibria import (BranchSettings, StripDropEnergy, _point, bistable_range, cli_main,
                                     compute_branches, newton, on_branch, self_crossing, shape_distance,
                                     theta_of)
from conftest import CHECK_CONTRACT

N = 24                      # coarse: the branches keep their structure, the tests stay fast


@pytest.fixture(scope="module")
def fig6():
    s = BranchSettings(length=4.6, area=1.5, spreading=(1.0, 4.6), segments=N, step=0.08)
    return s, compute_branches(s)


@pytest.mark.parametrize("kw", [dict(), dict(support=True, gravity=5.0)])
def test_gradient_is_exact_derivative_of_energy(kw):
    m = StripDropEnergy(BranchSettings(segments=N, **kw))
    k = N - 1 if not kw else N + 1
    u = np.random.default_rng(3).standard_normal(k) * 0.2
    if kw:
        u[0] = 0.01                                       # some nodes above, some below the support
    g = m.gradient(u, 3.0)
    eye = np.eye(k)
    h = 1e-6
    fd = np.array([(m.energy(u + h * eye[i], 3.0) - m.energy(u - h * eye[i], 3.0)) / (2 * h) for i in range(k)])
    assert np.max(np.abs(g - fd)) < 1e-7 * max(1.0, np.max(np.abs(g)))


def test_strip_on_support_rests_its_ends_and_the_support_carries_the_weight():
    s = BranchSettings(segments=N, support=True, gravity=0.5, spreading=(1.0, 3.0))
    m = StripDropEnergy(s)
    u, ok = newton(m, m.reduce(np.zeros(N)), 2.0, minimize=True, max_iter=150)
    assert ok
    p = _point(m, u, 2.0)
    z = p.x[:, 1]
    assert p.stable
    # penetration = local load / penalty; load = weight + Laplace pressure (~1/r) + contact-line pull
    assert z.min() > -10 * (s.gravity + 1.0) / s.penalty
    assert abs(z[0]) < 1e-4 and abs(z[-1]) < 1e-4         # the dry ends rest on the support
    assert z.max() > 1e-3                                 # the contact lines lift the strip beside the drop
    reaction = -s.penalty * m.ds * np.minimum(z, 0).sum()
    assert reaction == pytest.approx(s.gravity * s.length, rel=1e-8)   # the drop adds no net force


def test_bistability_between_open_and_encapsulated(fig6):
    s, branches = fig6
    rng = bistable_range(branches)
    assert rng, "no Delta with two stable equilibria"
    assert any(a < 4.0 < b for a, b in rng)               # figure 5b's Delta is bistable
    assert not any(a < 2.5 < b for a, b in rng)           # figure 5a's Delta has one stable state
    stable = [p for br in branches for p in br if p.stable and not p.crossing and abs(p.delta - 4.0) < 0.15]
    enc = sorted(p.encapsulation for p in stable)
    assert enc[-1] - enc[0] > 0.2                         # two distinct shapes, open and wrapped


def test_branches_are_continuous_curves_of_equilibria(fig6):
    s, branches = fig6
    m = StripDropEnergy(s)
    for br in branches:
        for p in br[::5]:
            assert np.max(np.abs(m.gradient(p.u, p.delta))) < 1e-7
        for a, b in zip(br[:-1], br[1:]):               # no jump to another branch between points
            dist = math.sqrt(float(np.sum((a.u - b.u) ** 2)) * m.ds + (a.delta - b.delta) ** 2)
            assert dist < 2.5 * s.step


def test_stability_changes_at_each_fold(fig6):
    _, branches = fig6
    folds = 0
    for br in branches:
        d = np.array([p.delta for p in br])
        for k in range(1, len(br) - 1):
            if (d[k] - d[k - 1]) * (d[k + 1] - d[k]) < 0:          # a turning point in Delta
                folds += 1
                # lowest Hessian eigenvalue crosses zero there (one eigenvalue per simple fold)
                assert br[k - 1].stable != br[k + 1].stable or abs(br[k].min_eig) < 1e-2
    assert folds >= 1


@pytest.mark.parametrize("delta, drag, duration, state", [(2.5, 1.04, 30.0, "open"),
                                                         (4.0, 0.3, 60.0, "encapsulated")])
def test_dynamic_end_state_is_a_stable_equilibrium_on_the_predicted_branch(fig6, delta, drag, duration, state):
    from pipeline.sim.scene import Scene
    from pipeline.sim.simulate import simulate
    s, branches = fig6
    scene = Scene.from_dict({"strip": {"length": 4.6, "segments": N}, "drop": {"area": 1.5, "spreading": delta},
                             "forces": {"drag": drag}, "run": {"duration": duration}})
    res = simulate(scene)
    assert res.final_state == state
    x = np.asarray(res.x[-1])
    m = StripDropEnergy(s)
    u, ok = newton(m, m.reduce(theta_of(x)), delta)
    assert ok
    p = _point(m, u, delta)
    assert p.stable and not p.crossing
    assert shape_distance(p.x, x) < 1e-3                  # the dynamics stopped on this equilibrium
    assert on_branch(branches, p, 0.05, m.ds)             # ... which the continuation had found


def test_shape_distance_removes_rigid_motion_and_sees_deformation():
    s = np.linspace(0, 1, 21)
    x = np.column_stack([s, 0.3 * s ** 2])
    c, si = math.cos(0.9), math.sin(0.9)
    y = x @ np.array([[c, si], [-si, c]]) + np.array([2.0, -1.0])
    assert shape_distance(x, y) < 1e-12
    z = x.copy()
    z[-1, 1] += 0.01
    assert 0.005 < shape_distance(x, z) < 0.011


def test_self_crossing_detects_a_loop():
    t = np.linspace(0, 1.8 * np.pi, 40)
    loop = np.column_stack([np.sin(t) + 0.3 * t, 1 - np.cos(t)])           # a curl that crosses itself
    arc = np.column_stack([np.cos(np.linspace(0, 3, 40)), np.sin(np.linspace(0, 3, 40))])
    assert self_crossing(loop) and not self_crossing(arc)


@pytest.mark.parametrize("kw", [dict(spreading=(3.0, 2.0)), dict(spreading=(1.0, 5.0)), dict(area=0.0),
                                dict(gravity=1.0), dict(gravity=-1.0, support=True), dict(segments=3)])
def test_bad_settings_are_refused(kw):
    with pytest.raises(ParameterError):
        BranchSettings(**kw)


def test_cli_writes_contract_outputs(tmp_path):
    out = tmp_path / "eq"
    from pipeline.cli import main
    assert main(["equilibria", "--length", "4.6", "--area", "1.5", "--spreading", "3.2:4.6", "--out", str(out),
                 "--segments", "16", "--no-dynamic"]) == 0
    df = pd.read_csv(out / "branches.csv")
    assert {"branch", "spreading", "encapsulation", "energy", "stable"} <= set(df.columns)
    assert df.spreading.between(3.2 - 1e-9, 4.6 + 1e-9).all()
    r = subprocess.run([sys.executable, str(CHECK_CONTRACT), "equilibria", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout


def test_cli_bad_range_is_one_line_exit_2(tmp_path, capsys):
    from pipeline.cli import main
    assert main(["equilibria", "--length", "4.6", "--area", "1.5", "--spreading", "2:9", "--out",
                 str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "spreading" in err[0]
    assert not (tmp_path / "y").exists()


def test_cli_bad_range_is_one_clear_error(tmp_path):
    ns = argparse.Namespace(length=4.6, area=1.5, spreading="4.6", out=str(tmp_path / "x"), gravity=0.0,
                            support=False, segments=16, no_dynamic=True)
    with pytest.raises(ParameterError, match="LO:HI"):
        cli_main(ns)
    assert not (tmp_path / "x").exists()
