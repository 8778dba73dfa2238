"""Synthetic recordings with ground truth (see docs/synth.md).

>>> from pipeline.synth import Scenario, Optics, render_recording
>>> paths = render_recording(Scenario.preset("fold-open"), "out/drop.avi", Optics(noise=0.02))  # doctest: +SKIP

Names are imported on first use, so that ``pipeline --help`` stays fast.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "Scenario": "scenario", "CenterlineHistory": "scenario", "PRESETS": "scenario",
    "Optics": "optics",
    "Renderer": "render", "render_frames": "render",
    "render_recording": "record", "truth_frames": "record", "truth_centerline": "record",
    "truth_summary": "record", "metadata": "record", "sidecar_paths": "record",
    "conditions_grid": "grid",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"pipeline.synth.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'pipeline.synth' has no attribute {name!r}")
