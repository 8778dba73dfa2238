"""Dimensional model of one experiment: lab units -> the simulator's units.

Per unit width the planar elastica uses (docs/bridge.md, design physics.md 1)

    B = E w h^3 / 12        bending stiffness            [N m^2]
    mu = rho_s w h          mass per unit length         [kg / m]
    gamma_hat = gamma w     capillary line force         [N]
    l_ec = sqrt(B / gamma_hat)                           [m]
    tau = l_ec^2 sqrt(mu / B)                            [s]
    G = mu g l_ec^3 / B     gravity number               [-]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from pipeline.errors import ParameterError

#: metadata keys the simulation needs (contracts.md "for simulation" + strip length)
REQUIRED_KEYS = ("strip_length_mm", "strip_thickness_mm", "strip_width_mm",
                 "youngs_modulus_pa", "strip_density_kg_m3")
DEFAULTS = {"liquid_density_kg_m3": 998.0, "surface_tension_n_m": 0.072, "gravity_m_s2": 9.81}


def _get(meta: Any, key: str) -> Any:
    if isinstance(meta, Mapping):
        return meta.get(key)
    return getattr(meta, key, None)


@dataclass(frozen=True)
class StripModel:
    """The strip, the liquid and gravity in SI units, with the derived scales.

    Parameters
    ----------
    length_m, thickness_m, width_m : float
        Strip length L, thickness h, width w [m].
    youngs_modulus_pa : float
        E [Pa].
    strip_density_kg_m3 : float
        rho_s [kg/m^3].
    liquid_density_kg_m3 : float
        rho [kg/m^3].
    surface_tension_n_m : float
        gamma [N/m].
    gravity_m_s2 : float
        g [m/s^2]; 0 means no weight.
    """

    length_m: float
    thickness_m: float
    width_m: float
    youngs_modulus_pa: float
    strip_density_kg_m3: float
    liquid_density_kg_m3: float = 998.0
    surface_tension_n_m: float = 0.072
    gravity_m_s2: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{f.name} must be a finite number, got {v!r}")
            if f.name == "gravity_m_s2":
                if v < 0:
                    raise ParameterError(f"gravity_m_s2 must be >= 0, got {v}")
            elif v <= 0:
                raise ParameterError(f"{f.name} must be > 0, got {v}")

    @classmethod
    def from_meta(cls, meta: Any, source: str | None = None) -> "StripModel":
        """Build from a RecordingMeta (or a mapping with the contracts.md keys, mm and SI).

        Raises
        ------
        ParameterError
            When a key the simulation needs is missing, naming it and ``source``.
        """
        missing = [k for k in REQUIRED_KEYS if _get(meta, k) in (None, "")]
        if missing:
            raise ParameterError(f"metadata lacks {', '.join(missing)}, needed to simulate the strip "
                                 f"(add them to the manifest row or the sidecar)", source=source)

        def num(key: str) -> float:
            v = _get(meta, key)
            if v in (None, ""):
                return DEFAULTS[key]
            try:
                return float(v)
            except (TypeError, ValueError):
                raise ParameterError(f"metadata {key} = {v!r} is not a number", source=source) from None

        try:
            return cls(length_m=num("strip_length_mm") * 1e-3,
                       thickness_m=num("strip_thickness_mm") * 1e-3,
                       width_m=num("strip_width_mm") * 1e-3,
                       youngs_modulus_pa=num("youngs_modulus_pa"),
                       strip_density_kg_m3=num("strip_density_kg_m3"),
                       liquid_density_kg_m3=num("liquid_density_kg_m3"),
                       surface_tension_n_m=num("surface_tension_n_m"),
                       gravity_m_s2=num("gravity_m_s2"))
        except ParameterError as exc:
            if source and exc.source is None:
                raise ParameterError(exc.detail, source=source) from None
            raise

    # derived quantities ------------------------------------------------------------
    @property
    def bending_stiffness(self) -> float:
        """B = E w h^3 / 12 [N m^2]."""
        return self.youngs_modulus_pa * self.width_m * self.thickness_m ** 3 / 12.0

    @property
    def mass_per_length(self) -> float:
        """mu = rho_s w h [kg/m]."""
        return self.strip_density_kg_m3 * self.width_m * self.thickness_m

    @property
    def line_tension(self) -> float:
        """gamma_hat = gamma w [N]."""
        return self.surface_tension_n_m * self.width_m

    @property
    def l_ec(self) -> float:
        """Elasto-capillary length sqrt(B / gamma_hat) [m]."""
        return math.sqrt(self.bending_stiffness / self.line_tension)

    @property
    def l_ec_mm(self) -> float:
        return self.l_ec * 1e3

    @property
    def tau(self) -> float:
        """Elastic time l_ec^2 sqrt(mu / B) [s]."""
        return self.l_ec ** 2 * math.sqrt(self.mass_per_length / self.bending_stiffness)

    @property
    def gravity_number(self) -> float:
        """G = mu g l_ec^3 / B [-]."""
        return self.mass_per_length * self.gravity_m_s2 * self.l_ec ** 3 / self.bending_stiffness

    @property
    def length_ec(self) -> float:
        """L / l_ec."""
        return self.length_m / self.l_ec

    def weber(self, radius_mm: float, velocity_m_s: float) -> float:
        """We = rho U^2 R / gamma."""
        return self.liquid_density_kg_m3 * velocity_m_s ** 2 * radius_mm * 1e-3 / self.surface_tension_n_m

    def to_dict(self) -> dict:
        return {"bending_stiffness_n_m2": self.bending_stiffness,
                "mass_per_length_kg_m": self.mass_per_length,
                "line_tension_n": self.line_tension,
                "l_ec_mm": self.l_ec_mm,
                "tau_s": self.tau,
                "gravity_number": self.gravity_number,
                "length_over_l_ec": self.length_ec}
