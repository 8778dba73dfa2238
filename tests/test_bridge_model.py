"""Dimensional model and scene construction of the bridge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.bridge.model import StripModel
from pipeline.bridge.scene import BridgeSettings, drop_area_mm2, scene_dict
from pipeline.errors import ParameterError

META = {"strip_length_mm": 12.0, "strip_thickness_mm": 0.08, "strip_width_mm": 1.5, "youngs_modulus_pa": 1.2e6,
        "strip_density_kg_m3": 1030.0}


def test_scales_match_closed_forms():
    m = StripModel.from_meta(META)
    E, h, w, rho_s, gam = 1.2e6, 0.08e-3, 1.5e-3, 1030.0, 0.072
    assert m.bending_stiffness == pytest.approx(E * w * h ** 3 / 12, rel=1e-12)
    # l_ec does not depend on the width: sqrt(E h^3 / (12 gamma))
    assert m.l_ec == pytest.approx(math.sqrt(E * h ** 3 / (12 * gam)), rel=1e-12)
    # tau = l_ec^2 sqrt(mu / B) = l_ec^2 sqrt(12 rho_s / (E h^2))
    assert m.tau == pytest.approx(m.l_ec ** 2 * math.sqrt(12 * rho_s / (E * h ** 2)), rel=1e-12)
    # G = mu g l_ec^3 / B = 12 rho_s g l_ec^3 / (E h^2)
    assert m.gravity_number == pytest.approx(12 * rho_s * 9.81 * m.l_ec ** 3 / (E * h ** 2), rel=1e-12)
    assert m.length_ec == pytest.approx(12e-3 / m.l_ec)


def test_scaling_laws_with_thickness():
    a = StripModel.from_meta(META)
    b = StripModel.from_meta({**META, "strip_thickness_mm": 0.16})
    assert b.l_ec / a.l_ec == pytest.approx(2 ** 1.5, rel=1e-12)       # l_ec ~ h^(3/2)
    assert b.tau / a.tau == pytest.approx(2 ** 2, rel=1e-12)          # tau ~ l_ec^2 / h ~ h^2
    assert StripModel.from_meta({**META, "strip_width_mm": 3.0}).l_ec == pytest.approx(a.l_ec, rel=1e-12)


def test_missing_metadata_is_named():
    meta = dict(META)
    del meta["youngs_modulus_pa"]
    with pytest.raises(ParameterError, match="youngs_modulus_pa") as exc:
        StripModel.from_meta(meta, source="drop03")
    assert "drop03" in str(exc.value)
    with pytest.raises(ParameterError, match="strip_density"):
        StripModel.from_meta({**META, "strip_density_kg_m3": -5})


def test_scene_area_spreading_and_centre_in_l_ec():
    m = StripModel.from_meta(META)
    lec = m.l_ec_mm
    sc, warns = scene_dict(m, radius_mm=1.5, spreading_mm=4.0, center_mm=5.0, duration_tau=3.0,
                           settings=BridgeSettings())
    assert warns == []
    assert sc["drop"]["area"] == pytest.approx(math.pi * 1.5 ** 2 / lec ** 2)
    assert sc["drop"]["spreading"] == pytest.approx(4.0 / lec)
    assert sc["drop"]["center"] == pytest.approx(5.0 / lec)
    assert sc["strip"]["length"] == pytest.approx(12.0 / lec)
    assert sc["forces"]["gravity"] == pytest.approx(m.gravity_number)
    assert sc["forces"]["support"] is True
    half, _ = scene_dict(m, 1.5, 4.0, 5.0, 3.0, BridgeSettings(area_rule="half-disk"))
    assert half["drop"]["area"] == pytest.approx(sc["drop"]["area"] / 2)
    assert drop_area_mm2(2.0, "disk") == pytest.approx(4 * np.pi)


def test_scene_builds_only_what_is_needed():
    m = StripModel.from_meta({**META, "gravity_m_s2": 0.0})
    sc, _ = scene_dict(m, 1.5, 4.0, None, 3.0, BridgeSettings(support=False))
    assert "gravity" not in sc["forces"] and "support" not in sc["forces"]
    assert sc["drop"]["center"] == pytest.approx(sc["strip"]["length"] / 2)


def test_wet_zone_past_the_end_is_moved_and_said():
    m = StripModel.from_meta(META)
    sc, warns = scene_dict(m, 1.5, 4.0, 11.5, 3.0, BridgeSettings())
    assert len(warns) == 1 and "moved" in warns[0]
    c, d, L = sc["drop"]["center"], sc["drop"]["spreading"], sc["strip"]["length"]
    assert c + d / 2 == pytest.approx(L)
    with pytest.raises(ParameterError, match="not shorter than the strip"):
        scene_dict(m, 1.5, 13.0, None, 3.0, BridgeSettings())


def test_settings_refuse_bad_values():
    with pytest.raises(ParameterError, match="area_rule"):
        BridgeSettings(area_rule="sphere")
    with pytest.raises(ParameterError, match="segments"):
        BridgeSettings(segments=3)
    with pytest.raises(ParameterError, match="sensitivity_sigma"):
        BridgeSettings(sensitivity_sigma=-1.0)
