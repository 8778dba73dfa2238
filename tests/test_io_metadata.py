"""Recording metadata: sidecar discovery, precedence, defaults, validation."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from pipeline.errors import InputError, ParameterError
from pipeline.io import RecordingMeta, load_metadata, write_recording
from pipeline.io.metadata import META_KEYS, sidecar_path


@pytest.fixture
def video(tmp_path):
    """A 3-frame TIFF whose file carries 2000 fps."""
    return write_recording(tmp_path / "drop07.tif", [np.zeros((8, 8), np.uint8)] * 3, fps=2000)


def sidecar(path, **values):
    path.write_text(json.dumps(values))
    return path


def test_sidecar_same_stem_and_defaults(video):
    sidecar(video.with_suffix(".json"), strip_length_mm=12.5, mm_per_px="0.02",
            youngs_modulus_pa=1.2e6)
    meta = load_metadata(video)
    assert meta.strip_length_mm == 12.5 and meta.mm_per_px == 0.02 and meta.youngs_modulus_pa == 1.2e6
    assert (meta.liquid_density_kg_m3, meta.surface_tension_n_m, meta.gravity_m_s2) == (998, 0.072, 9.81)
    assert meta.fps == 2000 and meta.fps_source == "file"
    assert meta.source == str(video.with_suffix(".json")) and meta.warnings == ()
    assert meta.missing_for_simulation() == ["strip_thickness_mm", "strip_width_mm", "strip_density_kg_m3"]
    d = meta.to_dict()
    assert set(META_KEYS) <= set(d) and d["strip_length_mm"] == 12.5 and d["warnings"] == []
    json.dumps(d)
    with pytest.raises(dataclasses.FrozenInstanceError):
        meta.fps = 1.0


def test_folder_sidecar_beside_folder(tmp_path):
    folder = write_recording(str(tmp_path) + "/drop07/", [np.zeros((4, 4), np.uint8)] * 2, fps=10)
    assert sidecar_path(folder) == tmp_path / "drop07.json"
    assert sidecar_path(str(folder) + "/") == tmp_path / "drop07.json"
    sidecar(tmp_path / "drop07.json", strip_length_mm=10, fps=5000)
    meta = load_metadata(str(folder) + "/")
    assert meta.fps == 5000 and meta.fps_source == "sidecar" and meta.warnings == ()


def test_precedence_override_sidecar_file(video, tmp_path):
    sidecar(video.with_suffix(".json"), strip_length_mm=10, fps=1000, gravity_m_s2=9.8)
    meta = load_metadata(video)
    assert meta.fps == 1000 and meta.fps_source == "sidecar" and meta.gravity_m_s2 == 9.8
    assert len(meta.warnings) == 1 and "1000" in meta.warnings[0] and "2000" in meta.warnings[0]
    meta = load_metadata(video, overrides={"fps": 3000, "strip_length_mm": "11", "id": "d7",
                                           "video": "drop07.tif", "gravity_m_s2": float("nan")})
    assert meta.fps == 3000 and meta.fps_source == "override" and meta.strip_length_mm == 11
    assert meta.gravity_m_s2 == 9.8      # NaN in a manifest cell = absent, the sidecar's value stays
    # agreeing values (within 0.1 %) give no warning
    meta = load_metadata(video, overrides={"fps": 2000.5, "strip_length_mm": 10})
    assert meta.warnings == ()
    # --meta FILE replaces the same-stem sidecar
    other = sidecar(tmp_path / "other.json", strip_length_mm=30)
    meta = load_metadata(video, meta_path=other)
    assert meta.strip_length_mm == 30 and meta.fps == 2000 and meta.source == str(other)


def test_fps_missing_is_an_error_only_when_asked(tmp_path):
    folder = write_recording(str(tmp_path) + "/f/", [np.zeros((4, 4), np.uint8)], fps=10)
    meta = load_metadata(folder, overrides={"strip_length_mm": 5})
    assert meta.fps is None and meta.fps_source is None
    with pytest.raises(ParameterError, match="fps unknown"):
        meta.require_fps()
    assert load_metadata(folder, overrides={"strip_length_mm": 5, "fps": 250}).require_fps() == 250


def test_unknown_keys_warn(video):
    sidecar(video.with_suffix(".json"), strip_length_mm=10, strip_lenght_mm=11)
    meta = load_metadata(video, overrides={"colour": "red"})
    assert any("strip_lenght_mm" in w and "drop07.json" in w for w in meta.warnings)
    assert any("colour" in w for w in meta.warnings)


@pytest.mark.parametrize("values,fragment", [
    ({"strip_length_mm": -3}, "strip_length_mm must be positive, got -3"),
    ({"strip_length_mm": 0}, "must be positive"),
    ({"strip_length_mm": "long"}, "strip_length_mm must be a number, got 'long'"),
    ({"strip_length_mm": True}, "must be a number"),
    ({"strip_length_mm": [1]}, "must be a number"),
    ({"strip_length_mm": 10, "fps": -1}, "fps must be positive"),
    ({"strip_length_mm": 10, "surface_tension_n_m": "inf"}, "must be finite"),
    ({"mm_per_px": 0.02}, "strip_length_mm is required"),
])
def test_validation_names_file_and_key(video, values, fragment):
    side = sidecar(video.with_suffix(".json"), **values)
    with pytest.raises(ParameterError) as exc:
        load_metadata(video)
    assert fragment in str(exc.value)
    assert "drop07" in str(exc.value)
    assert side.exists()


def test_bad_sidecar_files(video, tmp_path):
    side = video.with_suffix(".json")
    side.write_text('{"strip_length_mm": 10,\n "fps": }')
    with pytest.raises(InputError, match="line 2"):
        load_metadata(video)
    side.write_text("[1, 2]")
    with pytest.raises(InputError, match="JSON object"):
        load_metadata(video)
    with pytest.raises(InputError, match="not found"):
        load_metadata(video, meta_path=tmp_path / "absent.json")
    with pytest.raises(InputError, match="no such file"):
        load_metadata(tmp_path / "absent.avi")


def test_recording_meta_validates_directly():
    meta = RecordingMeta(strip_length_mm=10, fps=np.float64(500.0))
    assert meta.fps == 500.0 and type(meta.fps) is float
    with pytest.raises(ParameterError, match="youngs_modulus_pa must be positive"):
        RecordingMeta(strip_length_mm=10, youngs_modulus_pa=-1)
    with pytest.raises(ParameterError, match="strip_length_mm is required"):
        RecordingMeta(fps=100)
    with pytest.raises(ParameterError, match="must be positive"):
        meta.replace(mm_per_px=-0.1)


def test_intensity_gamma_is_an_optional_key_in_range(video):
    """``intensity_gamma`` (beyond contracts.md's keys) is read without an unknown-key warning, kept
    out of the contract's keys when absent, and refused outside [0.2, 5] naming the file."""
    sidecar(video.with_suffix(".json"), strip_length_mm=10, intensity_gamma=0.45)
    meta = load_metadata(video)
    assert meta.intensity_gamma == 0.45 and not meta.warnings
    assert meta.to_dict()["intensity_gamma"] == 0.45
    assert "intensity_gamma" not in META_KEYS
    sidecar(video.with_suffix(".json"), strip_length_mm=10)
    assert load_metadata(video).intensity_gamma is None
    assert "intensity_gamma" not in load_metadata(video).to_dict()
    for bad in (0.1, 7.0):
        sidecar(video.with_suffix(".json"), strip_length_mm=10, intensity_gamma=bad)
        with pytest.raises(ParameterError, match="intensity_gamma must lie in") as exc:
            load_metadata(video)
        assert "drop07" in str(exc.value)
