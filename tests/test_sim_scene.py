"""Scenes: TOML reading, refusal of impossible values, only the named physics is built."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import InputError, ParameterError
from pipeline.sim import Drop, Forces, Run, Scene, Strip
from pipeline.sim import forces as fmod


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_toml_scene_of_the_contract(tmp_path):
    p = write(tmp_path, """
[strip]
length = 4.6
segments = 100
left = "free"
right = "free"
[drop]
area = 1.5
spreading = 4.0
center = 2.3
[forces]
gravity = 0.0
support = false
drag = 1.04
[run]
duration = 8.4
tolerance = 1e-6
""")
    sc = Scene.from_toml(p)
    assert sc.name == "s"
    assert sc.strip.segments == 100 and sc.drop.area == 1.5 and sc.run.tolerance == 1e-6
    assert sc.wet_zone() == pytest.approx((0.3, 4.3))
    names = [c.name for c in fmod.build(sc)]
    assert names == ["drag", "capillary"]          # no weight term, no support


def test_only_named_physics_is_built():
    sc = Scene(strip=Strip(2.0, 10))
    assert fmod.build(sc) == []
    sc = Scene(strip=Strip(2.0, 10), forces=Forces(gravity=3.0, support=True))
    assert [c.name for c in fmod.build(sc)] == ["weight", "support"]


@pytest.mark.parametrize("kw, match", [
    (dict(drop=Drop(1.0, 5.0)), "spreading"),
    (dict(drop=Drop(1.0, 1.0, center=3.8)), "beyond the strip"),
    (dict(drop=Drop(1.0, 1.0, center=0.2)), "beyond the strip"),
])
def test_impossible_scenes_are_refused(kw, match):
    with pytest.raises(ParameterError, match=match):
        Scene(strip=Strip(4.0, 20), **kw)


@pytest.mark.parametrize("make, match", [
    (lambda: Drop(area=-1.0), "drop.area"),
    (lambda: Drop(area=1.0, spreading=0.0), "drop.spreading"),
    (lambda: Strip(length=1.0, segments=0), "segments"),
    (lambda: Strip(length=1.0, segments=1), "segments"),
    (lambda: Strip(length=-2.0), "strip.length"),
    (lambda: Strip(left="glued"), "strip.left"),
    (lambda: Forces(drag=-1.0), "forces.drag"),
    (lambda: Forces(gravity=float("nan")), "forces.gravity"),
    (lambda: Run(duration=0.0), "run.duration"),
    (lambda: Run(tolerance=0.0), "run.tolerance"),
])
def test_bad_values_name_the_value(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_bad_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        Scene.from_toml(tmp_path / "missing.toml")
    with pytest.raises(InputError, match="TOML"):
        Scene.from_toml(write(tmp_path, "[strip\nlength = 1"))
    with pytest.raises(ParameterError, match="unknown key strip.lenght"):
        Scene.from_toml(write(tmp_path, "[strip]\nlenght = 1.0\n"))
    with pytest.raises(ParameterError, match="strip.segments"):
        Scene.from_toml(write(tmp_path, "[strip]\nlength = 1.0\nsegments = 0\n"))
    with pytest.raises(ParameterError, match=r"\[strip\]"):
        Scene.from_toml(write(tmp_path, "[run]\nduration = 1.0\n"))


def test_initial_state_checks():
    x = np.column_stack([np.linspace(0, 2.2, 11), np.zeros(11)])
    with pytest.raises(ParameterError, match="initial_x segments"):
        Scene(strip=Strip(2.0, 10), initial_x=x)
    x = np.column_stack([np.linspace(0, 2.0, 11), np.full(11, -0.1)])
    with pytest.raises(ParameterError, match="below the support"):
        Scene(strip=Strip(2.0, 10), forces=Forces(support=True), initial_x=x)
    sc = Scene(strip=Strip(2.0, 10))
    assert np.allclose(sc.x0()[:, 1], 0) and sc.x0()[0, 0] == 0 and sc.x0()[-1, 0] == pytest.approx(2.0)
