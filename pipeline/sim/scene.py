"""Dimensionless scenes: what the simulator is asked to compute.

Units: lengths in l_ec, time in tau = l_ec^2 sqrt(mu / B), forces in
gamma_hat (so B = mu = gamma_hat = 1).  A scene is made of frozen
dataclasses, each validated when built; :meth:`Scene.from_toml` and
:meth:`Scene.from_dict` read the TOML layout of contracts.md.  A scene holds
only the physics it names: ``drop=None`` builds no capillary force, zero
gravity no weight, zero drag no drag, ``support=False`` no support.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from pipeline.errors import InputError, ParameterError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

ENDS = ("free", "clamped", "pinned")


def _num(value, name: str, *, positive=False, nonneg=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    if integer and v != int(v):
        raise ParameterError(f"{name} must be a whole number, got {value!r}")
    if positive and not v > 0:
        raise ParameterError(f"{name} must be > 0, got {value!r}")
    if nonneg and not v >= 0:
        raise ParameterError(f"{name} must be >= 0, got {value!r}")
    return v


@dataclass(frozen=True)
class Strip:
    """The elastic strip.

    Parameters
    ----------
    length : float
        L / l_ec, > 0.
    segments : int
        Number of segments N (>= 2).
    left, right : {"free", "clamped", "pinned"}
        End conditions; clamped means held at its initial position with the
        tangent along +x, pinned held at its position, free ends carry no load.
    """

    length: float = 4.6
    segments: int = 100
    left: str = "free"
    right: str = "free"

    def __post_init__(self):
        _num(self.length, "strip.length (L / l_ec)", positive=True)
        _num(self.segments, "strip.segments (number of segments)", positive=True, integer=True)
        if int(self.segments) < 2:
            raise ParameterError(f"strip.segments must be >= 2 (no segments, no strip), got {self.segments}")
        object.__setattr__(self, "segments", int(self.segments))
        object.__setattr__(self, "length", float(self.length))
        for side in ("left", "right"):
            v = getattr(self, side)
            if v not in ENDS:
                raise ParameterError(f"strip.{side} must be one of {', '.join(ENDS)}, got {v!r}")

    @property
    def ds(self) -> float:
        """Segment length L / N (l_ec)."""
        return self.length / self.segments


@dataclass(frozen=True)
class Drop:
    """The quasi-static drop, pinned on the wet zone [center - spreading/2, center + spreading/2].

    Parameters
    ----------
    area : float
        A / l_ec^2, > 0.
    spreading : float
        Delta / l_ec, > 0 (and <= L, checked by the scene).
    center : float, optional
        Arc length of the wet zone's middle (l_ec); default L / 2.
    """

    area: float = 1.5
    spreading: float = 4.0
    center: float | None = None

    def __post_init__(self):
        _num(self.area, "drop.area (A / l_ec^2)", positive=True)
        _num(self.spreading, "drop.spreading (Delta / l_ec)", positive=True)
        if self.center is not None:
            _num(self.center, "drop.center (arc length of the wet zone's middle)")


@dataclass(frozen=True)
class Forces:
    """External forces; each is built only when named (non-zero / true).

    Parameters
    ----------
    gravity : float
        G = mu g l_ec^3 / B (>= 0); weight along -z.
    support : bool
        Rigid support at z = 0 (impulse-based inelastic contact).
    drag : float
        Viscous drag c l_ec^2 / sqrt(mu B) (>= 0).
    """

    gravity: float = 0.0
    support: bool = False
    drag: float = 0.0

    def __post_init__(self):
        _num(self.gravity, "forces.gravity (G)", nonneg=True)
        _num(self.drag, "forces.drag", nonneg=True)
        if not isinstance(self.support, (bool, np.bool_)):
            raise ParameterError(f"forces.support must be true or false, got {self.support!r}")


@dataclass(frozen=True)
class Run:
    """Run controls.

    Parameters
    ----------
    duration : float
        Simulated time (tau), > 0.
    tolerance : float
        Local error tolerance of the integrator (l_ec per step), in (0, 0.1].
    n_output : int
        Number of evenly spaced output times in [0, duration] (>= 2).
    output_times : tuple of float, optional
        Explicit output times (tau), increasing, within [0, duration];
        overrides n_output.
    max_steps : int
        Refuse to take more steps than this (a run that needs more stops with
        a SimulationError).
    self_contact : bool
        Detect and resolve contact of the strip with itself.
    """

    duration: float = 8.4
    tolerance: float = 1e-4
    n_output: int = 201
    output_times: tuple | None = None
    max_steps: int = 2_000_000
    self_contact: bool = True

    def __post_init__(self):
        _num(self.duration, "run.duration", positive=True)
        _num(self.tolerance, "run.tolerance", positive=True)
        if self.tolerance > 0.1:
            raise ParameterError(f"run.tolerance must be <= 0.1 (a local error in l_ec), got {self.tolerance}")
        _num(self.n_output, "run.n_output", positive=True, integer=True)
        if int(self.n_output) < 2:
            raise ParameterError(f"run.n_output must be >= 2, got {self.n_output}")
        object.__setattr__(self, "n_output", int(self.n_output))
        _num(self.max_steps, "run.max_steps", positive=True, integer=True)
        if self.output_times is not None:
            t = np.asarray(self.output_times, dtype=float)
            if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
                raise ParameterError("run.output_times must be a non-empty list of finite times")
            if np.any(np.diff(t) <= 0) or t[0] < 0 or t[-1] > self.duration * (1 + 1e-12):
                raise ParameterError(f"run.output_times must increase within [0, duration={self.duration}]")
            object.__setattr__(self, "output_times", tuple(float(x) for x in t))

    def times(self) -> np.ndarray:
        """Output times (tau), shape (n_out,)."""
        if self.output_times is not None:
            return np.array(self.output_times)
        return np.linspace(0.0, self.duration, self.n_output)


@dataclass(frozen=True)
class Scene:
    """A dimensionless scene (see module doc and contracts.md).

    Parameters
    ----------
    strip, drop, forces, run
        The parts; ``drop=None`` means no drop.
    name : str
        Used in messages and in the summary.
    initial_x, initial_v : ndarray, shape (N+1, 2), optional
        Initial node positions and velocities; default flat, at rest, on
        z = 0 with the left end at x = 0.  Positions must have segments of
        length L / N (relative error < 1e-9).
    """

    strip: Strip = field(default_factory=Strip)
    drop: Drop | None = None
    forces: Forces = field(default_factory=Forces)
    run: Run = field(default_factory=Run)
    name: str = "scene"
    initial_x: np.ndarray | None = field(default=None, compare=False, repr=False)
    initial_v: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        L = self.strip.length
        if self.drop is not None:
            d = self.drop
            if d.spreading > L * (1 + 1e-12):
                raise ParameterError(f"scene {self.name}: drop.spreading Delta = {d.spreading} exceeds the "
                                     f"strip length L = {L}; the wet zone must fit on the strip")
            s1, s2 = self.wet_zone()
            tol = 1e-12 * L
            if s1 < -tol or s2 > L + tol:
                raise ParameterError(f"scene {self.name}: the wet zone [{s1:g}, {s2:g}] (drop.center = "
                                     f"{self.drop_center():g}, spreading = {d.spreading:g}) goes beyond the "
                                     f"strip's ends [0, {L:g}]")
            if d.spreading < self.strip.ds:
                pass  # allowed: contact points on one segment
        n = self.strip.segments + 1
        for nm in ("initial_x", "initial_v"):
            a = getattr(self, nm)
            if a is None:
                continue
            a = np.array(a, dtype=float)
            if a.shape != (n, 2) or not np.all(np.isfinite(a)):
                raise ParameterError(f"scene {self.name}: {nm} must be a finite array of shape ({n}, 2), "
                                     f"got {a.shape}")
            object.__setattr__(self, nm, a)
        if self.initial_x is not None:
            e = np.hypot(*np.diff(self.initial_x, axis=0).T)
            err = np.max(np.abs(e - self.strip.ds)) / self.strip.ds
            if err > 1e-9:
                raise ParameterError(f"scene {self.name}: initial_x segments must have length L/N = "
                                     f"{self.strip.ds:g} (relative error {err:.2e})")
        if self.forces.support:
            x0 = self.x0()
            if np.min(x0[:, 1]) < -1e-12:
                raise ParameterError(f"scene {self.name}: the initial strip goes below the support z = 0 "
                                     f"(min z = {np.min(x0[:, 1]):.3g})")

    # -- derived -------------------------------------------------------------
    def drop_center(self) -> float:
        if self.drop is None:
            raise ParameterError(f"scene {self.name} has no drop")
        return self.strip.length / 2 if self.drop.center is None else float(self.drop.center)

    def wet_zone(self) -> tuple[float, float]:
        """(S1, S2), arc lengths of the contact points (l_ec)."""
        c = self.drop_center()
        h = 0.5 * self.drop.spreading
        s1, s2 = c - h, c + h
        L = self.strip.length
        if abs(s1) < 1e-12 * L:
            s1 = 0.0
        if abs(s2 - L) < 1e-12 * L:
            s2 = L
        return s1, s2

    def x0(self) -> np.ndarray:
        """Initial node positions, shape (N+1, 2)."""
        if self.initial_x is not None:
            return self.initial_x.copy()
        s = np.linspace(0.0, self.strip.length, self.strip.segments + 1)
        return np.column_stack([s, np.zeros_like(s)])

    def v0(self) -> np.ndarray:
        """Initial node velocities, shape (N+1, 2)."""
        if self.initial_v is not None:
            return self.initial_v.copy()
        return np.zeros((self.strip.segments + 1, 2))

    def initial_state_description(self) -> str:
        if self.initial_x is None and self.initial_v is None:
            return "flat, at rest, on z = 0, left end at x = 0"
        return ("given positions" if self.initial_x is not None else "flat on z = 0") + ", " + \
               ("given velocities" if self.initial_v is not None else "at rest")

    def replace(self, **kw) -> "Scene":
        """A copy with some parts replaced (``strip=``, ``drop=``, ``forces=``, ``run=``, ``name=``)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d.update(kw)
        return Scene(**d)

    def to_dict(self) -> dict:
        """The TOML layout of contracts.md (for the summary)."""
        out = {"strip": {"length": self.strip.length, "segments": self.strip.segments,
                         "left": self.strip.left, "right": self.strip.right},
               "forces": {"gravity": self.forces.gravity, "support": bool(self.forces.support),
                          "drag": self.forces.drag},
               "run": {"duration": self.run.duration, "tolerance": self.run.tolerance}}
        if self.drop is not None:
            out["drop"] = {"area": self.drop.area, "spreading": self.drop.spreading, "center": self.drop_center()}
        return out

    # -- readers -------------------------------------------------------------
    @classmethod
    def from_dict(cls, d: dict, name: str = "scene") -> "Scene":
        """Build from the TOML layout of contracts.md (unknown keys are refused)."""
        if not isinstance(d, dict):
            raise ParameterError(f"scene {name}: expected a table, got {type(d).__name__}")
        known = {"strip": Strip, "drop": Drop, "forces": Forces, "run": Run}
        for k in d:
            if k not in known and k not in ("name", "initial"):
                raise ParameterError(f"scene {name}: unknown section [{k}] (known: {', '.join(known)})")
        parts = {}
        for sec, klass in known.items():
            if sec not in d:
                continue
            tab = d[sec]
            if not isinstance(tab, dict):
                raise ParameterError(f"scene {name}: [{sec}] must be a table")
            allowed = {f.name for f in fields(klass)}
            for k in tab:
                if k not in allowed:
                    raise ParameterError(f"scene {name}: unknown key {sec}.{k} (known: {', '.join(sorted(allowed))})")
            kw = dict(tab)
            if sec == "run" and "output_times" in kw:
                kw["output_times"] = tuple(kw["output_times"])
            try:
                parts[sec] = klass(**kw)
            except ParameterError as exc:
                raise ParameterError(f"scene {name}: {exc}") from None
        if "strip" not in d:
            raise ParameterError(f"scene {name}: a [strip] section is required")
        init = d.get("initial", {})
        extra = {}
        if init:
            if not isinstance(init, dict):
                raise ParameterError(f"scene {name}: [initial] must be a table")
            for k in init:
                if k not in ("z", "angle", "vz"):
                    raise ParameterError(f"scene {name}: unknown key initial.{k} (known: angle, vz, z)")
            st = parts["strip"]
            z0 = _num(init.get("z", 0.0), "initial.z (height of the left end)")
            ang = _num(init.get("angle", 0.0), "initial.angle (tilt, radians)")
            vz = _num(init.get("vz", 0.0), "initial.vz (vertical velocity)")
            s = np.linspace(0.0, st.length, st.segments + 1)
            extra["initial_x"] = np.column_stack([s * math.cos(ang), z0 + s * math.sin(ang)])
            extra["initial_v"] = np.column_stack([np.zeros_like(s), np.full_like(s, vz)])
        return cls(name=str(d.get("name", name)), **parts, **extra)

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> "Scene":
        """Read a scene file (contracts.md layout)."""
        p = Path(path)
        if not p.is_file():
            raise InputError("scene file not found", source=str(p))
        try:
            d = tomllib.loads(p.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"not a valid TOML scene: {exc}", source=str(p)) from None
        return cls.from_dict(d, name=p.stem)
