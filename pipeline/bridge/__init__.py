"""Experiment -> scene, comparison, batch runs (see docs/bridge.md)."""

from pipeline.bridge.model import StripModel
from pipeline.bridge.scene import AREA_RULES, BridgeSettings, drop_area_mm2, scene_dict
from pipeline.bridge.compare import align_rigid, resample_polyline, shape_error

__all__ = ["StripModel", "BridgeSettings", "AREA_RULES", "drop_area_mm2", "scene_dict", "align_rigid",
           "resample_polyline", "shape_error", "run_manifest"]


def run_manifest(*args, **kwargs):
    """See :func:`pipeline.bridge.batch.run_manifest`."""
    from pipeline.bridge.batch import run_manifest as _run
    return _run(*args, **kwargs)
