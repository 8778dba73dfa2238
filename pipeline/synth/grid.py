"""Grids of conditions for tests and benchmarks (scale, noise, blur, drop size, fold shape...)."""

from __future__ import annotations

import itertools
from dataclasses import fields
from typing import Iterator, Sequence

from pipeline.errors import ParameterError
from pipeline.synth.optics import Optics
from pipeline.synth.scenario import Scenario

#: pseudo-axes given in pixels, converted with the grid point's mm_per_px
_PX_AXES = {"drop_radius_px": "drop_radius_mm", "strip_thickness_px": "strip_thickness_mm"}


def conditions_grid(scenario: Scenario | None = None, optics: Optics | None = None,
                    **axes: Sequence) -> Iterator[tuple[dict, Scenario, Optics]]:
    """Every combination of the values given per axis.

    Parameters
    ----------
    scenario, optics : optional
        The base point (defaults: ``Scenario()``, ``Optics()``).
    **axes : sequence
        ``name=[values...]`` where name is a :class:`Scenario` field, an
        :class:`Optics` field, ``preset`` (a :data:`~pipeline.synth.scenario.PRESETS`
        name), or ``drop_radius_px`` / ``strip_thickness_px`` (converted to mm
        with the point's scale).

    Yields
    ------
    (point, scenario, optics)
        ``point``: the axis values of this combination.

    Examples
    --------
    >>> for point, sc, op in conditions_grid(mm_per_px=[0.02, 0.03], noise=[0.0, 0.02]):  # doctest: +SKIP
    ...     render_recording(sc, f"grid/{point['mm_per_px']}_{point['noise']}.avi", op)
    """
    scenario = Scenario() if scenario is None else scenario
    optics = Optics() if optics is None else optics
    s_fields = {f.name for f in fields(Scenario)} - {"history"}
    o_fields = {f.name for f in fields(Optics)}
    for name, values in axes.items():
        if name not in s_fields | o_fields | set(_PX_AXES) | {"preset"}:
            raise ParameterError(f"unknown grid axis {name!r}: use Scenario or Optics field names, 'preset', "
                                 f"or {', '.join(_PX_AXES)}", source="synth grid")
        if isinstance(values, (str, bytes)) or len(values) == 0:
            raise ParameterError(f"grid axis {name!r} needs a non-empty list of values", source="synth grid")
    names = list(axes)
    for combo in itertools.product(*(axes[n] for n in names)):
        point = dict(zip(names, combo))
        s_kw = {k: v for k, v in point.items() if k in s_fields}
        o_kw = {k: v for k, v in point.items() if k in o_fields}
        scale = s_kw.get("mm_per_px", scenario.mm_per_px)
        for k, field in _PX_AXES.items():
            if k in point:
                s_kw[field] = point[k] * scale
        if "preset" in point:
            from pipeline.synth.scenario import PRESETS
            if point["preset"] not in PRESETS:
                raise ParameterError(f"unknown preset {point['preset']!r}", source="synth grid")
            s_kw = {**PRESETS[point["preset"]], **s_kw}
        yield point, scenario.replace(**s_kw), optics.replace(**o_kw)
