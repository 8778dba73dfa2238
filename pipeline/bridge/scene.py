"""Experiment -> dimensionless simulator scene (docs/bridge.md "Scene").

The scene holds only what the experiment needs: the strip (free ends), the
drop (area from the measured radius, spreading predicted from the measured
speed, wet zone centred where the drop hit), weight (when g > 0) and the
support.  Lengths are in l_ec, times in tau.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from pipeline.bridge.model import StripModel
from pipeline.errors import ParameterError

#: drop area rules: 2-D liquid area A from the measured drop radius R
AREA_RULES = {
    "disk": math.pi,            # A = pi R^2: the drop's cross-section, as it falls
    "half-disk": math.pi / 2,   # A = pi R^2 / 2: a hemispherical cap of radius R
}


@dataclass(frozen=True)
class BridgeSettings:
    """How an experiment becomes a scene and how it is compared.

    Parameters
    ----------
    area_rule : str
        ``"disk"`` (A = pi R^2, default) or ``"half-disk"`` (A = pi R^2 / 2).
    segments : int
        Strip segments of the nominal run; the coarse and fine runs use
        ``segments // 2`` and ``2 * segments``.
    drag : float or None
        Viscous drag c l_ec^2 / sqrt(mu B); None (default): the seed's figure-5
        value read as 1.04 (l_ec / L)^2, i.e. c L^2 / sqrt(mu B) = 1.04 (the
        reading under which the simulator reproduces the seed's selection,
        docs/sim.md "Known limits").
    duration_tau : float or None
        Simulated time [tau]; None: the recording's time after impact, clipped
        to [min_duration_tau, max_duration_tau].
    min_duration_tau, max_duration_tau : float
        Bounds on the automatic duration [tau].
    tolerance : float or None
        Integrator tolerance passed to the scene (None: the simulator's default).
    n_output : int
        Stored output times of each run.
    sensitivity_sigma : float
        Sensitivity runs at Delta +- sensitivity_sigma * sigma(Delta) (law stderr and scatter); 0: none.
    numerics : bool
        Run a coarse and a fine simulation to estimate the numerical error.
    gravity : bool
        Include the strip's weight (when the metadata's g > 0).
    support : bool
        Include the rigid support at z = 0.
    """

    area_rule: str = "disk"
    segments: int = 40
    drag: float | None = None
    duration_tau: float | None = None
    min_duration_tau: float = 2.0
    max_duration_tau: float = 12.0
    tolerance: float | None = None
    n_output: int = 41
    sensitivity_sigma: float = 1.0
    numerics: bool = True
    gravity: bool = True
    support: bool = True

    def __post_init__(self) -> None:
        if self.area_rule not in AREA_RULES:
            raise ParameterError(f"area_rule must be one of {', '.join(AREA_RULES)}, got {self.area_rule!r}")
        if not (isinstance(self.segments, int) and self.segments >= 8):
            raise ParameterError(f"segments must be an integer >= 8, got {self.segments!r}")
        if self.drag is not None and not (math.isfinite(self.drag) and self.drag >= 0):
            raise ParameterError(f"drag must be >= 0, got {self.drag}")
        if self.duration_tau is not None and not (math.isfinite(self.duration_tau) and self.duration_tau > 0):
            raise ParameterError(f"duration_tau must be > 0, got {self.duration_tau}")
        if not 0 < self.min_duration_tau <= self.max_duration_tau:
            raise ParameterError("need 0 < min_duration_tau <= max_duration_tau, got "
                                 f"{self.min_duration_tau}, {self.max_duration_tau}")
        if self.tolerance is not None and not self.tolerance > 0:
            raise ParameterError(f"tolerance must be > 0, got {self.tolerance}")
        if not (isinstance(self.n_output, int) and self.n_output >= 2):
            raise ParameterError(f"n_output must be an integer >= 2, got {self.n_output!r}")
        if not (math.isfinite(self.sensitivity_sigma) and self.sensitivity_sigma >= 0):
            raise ParameterError(f"sensitivity_sigma must be >= 0, got {self.sensitivity_sigma}")

    def to_dict(self) -> dict:
        return asdict(self)


#: the seed's figure-5 drag coefficient
SEED_DRAG = 1.04


def seed_drag(length_ec: float) -> float:
    """The seed's drag read as 1.04 (l_ec / L)^2 (c L^2 / sqrt(mu B) = 1.04), for L / l_ec = ``length_ec``."""
    return SEED_DRAG / length_ec ** 2


def drop_area_mm2(radius_mm: float, rule: str = "disk") -> float:
    """2-D liquid area [mm^2] from the drop radius [mm] by ``rule`` (AREA_RULES)."""
    if rule not in AREA_RULES:
        raise ParameterError(f"unknown area rule {rule!r}; choose one of {', '.join(AREA_RULES)}")
    return AREA_RULES[rule] * radius_mm ** 2


def scene_dict(model: StripModel, radius_mm: float, spreading_mm: float, center_mm: float | None,
               duration_tau: float, settings: BridgeSettings, segments: int | None = None,
               source: str | None = None) -> tuple[dict, list[str]]:
    """The scene, as the contracts.md TOML layout, for one experiment.

    Parameters
    ----------
    model : StripModel
        Strip, liquid, gravity.
    radius_mm : float
        Measured drop radius R [mm].
    spreading_mm : float
        Wet length Delta [mm] (predicted from the measured speed).
    center_mm : float or None
        Arc length of the wet zone's middle [mm] (where the drop hit); None: L/2.
    duration_tau : float
        Simulated time [tau].
    settings : BridgeSettings
    segments : int, optional
        Overrides ``settings.segments`` (coarse / fine runs).

    Returns
    -------
    scene : dict
        ``{"strip": ..., "drop": ..., "forces": ..., "run": ...}`` dimensionless.
    warnings : list of str
        What had to be adjusted (a wet zone moved inside the strip).

    Raises
    ------
    ParameterError
        A non-positive radius or spreading, or a wet zone longer than the strip.
    """
    warnings: list[str] = []
    if not (math.isfinite(radius_mm) and radius_mm > 0):
        raise ParameterError(f"drop radius must be > 0 mm, got {radius_mm}", source=source)
    if not (math.isfinite(spreading_mm) and spreading_mm > 0):
        raise ParameterError(f"spreading must be > 0 mm, got {spreading_mm}", source=source)
    lec = model.l_ec_mm
    length = model.length_ec
    delta = spreading_mm / lec
    if delta >= length:
        raise ParameterError(f"predicted spreading {spreading_mm:.3g} mm is not shorter than the strip "
                             f"({model.length_m * 1e3:.3g} mm): the drop would wet the whole strip", source=source)
    center = length / 2 if center_mm is None or not math.isfinite(center_mm) else center_mm / lec
    lo, hi = delta / 2, length - delta / 2
    if not lo <= center <= hi:
        clipped = min(max(center, lo), hi)
        warnings.append(f"wet zone centre {center * lec:.3g} mm would put the wet zone past the strip's end; "
                        f"moved to {clipped * lec:.3g} mm")
        center = clipped
    area = drop_area_mm2(radius_mm, settings.area_rule) / lec ** 2
    forces: dict = {"drag": seed_drag(length) if settings.drag is None else settings.drag}
    if settings.gravity and model.gravity_m_s2 > 0:
        forces["gravity"] = model.gravity_number
    if settings.support:
        forces["support"] = True
    run: dict = {"duration": float(duration_tau), "n_output": settings.n_output}
    if settings.tolerance is not None:
        run["tolerance"] = settings.tolerance
    scene = {"strip": {"length": length, "segments": int(segments or settings.segments),
                       "left": "free", "right": "free"},
             "drop": {"area": area, "spreading": delta, "center": center},
             "forces": forces,
             "run": run}
    return scene, warnings
