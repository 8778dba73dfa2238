"""The HTML report: content from tables, every figure loads in headless Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.report import write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def chromium(args: list[str], tmp: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    """Headless Chromium with the flags that keep it offline and quiet."""
    if CHROMIUM is None:
        pytest.fail("chromium not installed: apt-get install -y chromium (.ci/run installs it)")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp / 'chromium-profile'}", "--virtual-time-budget=5000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def load_check(html: Path, tmp: Path) -> tuple[int, int, str]:
    """(images, broken images, text) as the page's own onload check wrote them into the DOM."""
    r = chromium(["--dump-dom", html.resolve().as_uri()], tmp)
    m = re.search(r'<div id="load-check"[^>]*data-images="(\d+)"[^>]*data-broken="(\d+)"[^>]*>([^<]*)<', r.stdout)
    assert m, f"no load-check marker in the DOM (chromium rc {r.returncode}): {r.stderr[-500:]}"
    return int(m.group(1)), int(m.group(2)), m.group(3)


def screenshot_is_not_blank(html: Path, tmp: Path) -> None:
    shot = tmp / "shot.png"
    chromium([f"--screenshot={shot}", "--window-size=1200,1600", html.resolve().as_uri()], tmp)
    assert shot.is_file(), "chromium wrote no screenshot"
    import matplotlib.image as mpimg
    a = mpimg.imread(shot)[..., :3]
    assert a.std() > 0.02, "the screenshot is blank"


def make_run(tmp: Path) -> Path:
    """A run folder with the tables a run writes (no recordings' media)."""
    rng = np.random.default_rng(3)
    run = tmp / "run"
    (run / "fit").mkdir(parents=True)
    r = np.repeat([1.2, 1.6], 6)
    u = np.tile(np.linspace(0.5, 1.5, 6), 2)
    we = 998 * u ** 2 * r * 1e-3 / 0.072
    d0 = np.where(r < 1.4, 2.0, 2.6)
    delta = d0 + 2 * r * 0.3 * np.sqrt(we) + rng.normal(0, 0.05, r.size)
    pd.DataFrame({"id": [f"d{i}" for i in range(12)], "radius_mm": r, "spreading_mm": delta, "velocity_m_s": u,
                  "series": np.where(r < 1.4, "R1.20", "R1.60")}).to_csv(run / "fit" / "data.csv", index=False)
    est = lambda v, e: {"value": v, "stderr": e, "ci95": [v - 2 * e, v + 2 * e]}  # noqa: E731
    (run / "fit.json").write_text(json.dumps({"prefactor": est(0.3, 0.01), "exponent": {"value": 0.5, "fixed": True},
                                              "delta0_mm": {"R1.20": est(2.0, 0.05), "R1.60": est(2.6, 0.05)},
                                              "n_points": 12, "residual_rms_mm": 0.05}))
    ex = pd.DataFrame({"id": ["d0", "d1", "bad"], "drop_radius_mm": [1.2, 1.6, None],
                       "impact_velocity_m_s": [0.5, 1.5, None], "weber": [4.2, 50.0, None],
                       "spreading_measured_mm": [3.1, 7.0, None], "spreading_predicted_mm": [3.2, 6.8, None],
                       "spreading_predicted_stderr_mm": [0.1, 0.2, None],
                       "final_state_observed": ["open", "encapsulated", None],
                       "final_state_predicted": ["open", "encapsulated", None], "shape_error": [0.03, 0.05, None],
                       "numerical_error": [1e-3, 2e-3, None], "numerical_error_coarse": [4e-3, 8e-3, None],
                       "length_over_l_ec": [10.0, 10.0, None], "spreading_measured_over_l_ec": [2.5, 5.0, None],
                       "status": ["ok", "ok", "track: no drop found in bad.avi"]})
    ex.to_csv(run / "experiments.csv", index=False)
    pd.DataFrame([{"id": "d1", "stage": "track", "message": "contact line lost in frame 12"}]).to_csv(
        run / "warnings.csv", index=False)
    (run / "sweep").mkdir()
    pd.DataFrame({"spreading": [2, 3, 4, 5], "length": [10] * 4,
                  "final_state": ["open", "open", "encapsulated", "encapsulated"], "status": ["ok"] * 4}).to_csv(
        run / "sweep" / "sweep.csv", index=False)
    return run


def test_report_content_and_tables(tmp_path):
    run = make_run(tmp_path)
    page = write_report(run)
    html = page.read_text()
    assert page == run / "report" / "index.html"
    assert "contact line lost in frame 12" in html           # a tracker warning is listed
    assert "no drop found in bad.avi" in html                # a failed recording is listed
    assert "R1.60" in html and "0.3" in html                 # the fit table
    for name in ("experiments", "dataset_summary", "fit_parameters", "warnings", "sweep"):
        assert (run / "report" / f"{name}.csv").is_file()
    fp = pd.read_csv(run / "report" / "fit_parameters.csv")
    assert fp.loc[fp["parameter"] == "prefactor a", "value"].item() == pytest.approx(0.3)
    assert "src=\"http" not in html and "src='http" not in html   # nothing to fetch: opens offline


def test_report_opens_in_chromium_with_every_figure(tmp_path):
    run = make_run(tmp_path)
    page = write_report(run)
    n_tags = page.read_text().count("<img ")
    assert n_tags >= 4                     # collapse, Delta scatter, phase diagram, error budget
    images, broken, text = load_check(page, tmp_path)
    assert images == n_tags and broken == 0, text
    screenshot_is_not_blank(page, tmp_path)


def test_load_check_detects_a_broken_figure(tmp_path):
    run = make_run(tmp_path)
    page = write_report(run)
    bad = tmp_path / "bad.html"
    bad.write_text(page.read_text().replace("<h2>Warnings", '<img alt="corrupt" src="data:image/png;base64,AAAA">'
                                            "<h2>Warnings", 1))
    images, broken, text = load_check(bad, tmp_path)
    assert broken == 1 and "corrupt" in text


@pytest.mark.parametrize("lighting", ["backlit", "frontlit"])
def test_origin_registration_matches_the_synthetic_truth(lighting):
    from pipeline.errors import MeasurementError
    from pipeline.report.overlay import estimate_origin_px
    from pipeline.synth import Optics, Renderer, Scenario
    sc = Scenario(n_frames=20, impact_frame=12.4, strip_left_px=57.3, strip_row_px=180.6, strip_length_mm=7.0, mm_per_px=0.02)
    frame0 = Renderer(sc, Optics(lighting=lighting), 3).frame(0)
    col, row = estimate_origin_px(frame0, sc.mm_per_px, sc.strip_length_mm)
    assert col == pytest.approx(sc.origin_px[0], abs=0.6)
    assert row == pytest.approx(sc.origin_px[1], abs=0.6)
    with pytest.raises(MeasurementError, match="px long"):
        estimate_origin_px(frame0, sc.mm_per_px, 2 * sc.strip_length_mm)   # the strip is not that long
