"""The force components a scene can name; each is built only when named.

Every component has ``energy(q) -> float`` (its potential, 0 when it has
none) and hands its parameters to the implicit stepper.  Forces on the nodes
are lumped: a distributed force density ``p`` gives ``m_k p`` on node ``k``
(``m_k = ds`` inside, ``ds / 2`` at the ends).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline.sim import drop as dropmod


class Force(Protocol):
    name: str

    def energy(self, q: np.ndarray) -> float:
        """Potential energy of the force at node positions q (shape (N+1, 2))."""


@dataclass(frozen=True)
class Weight:
    """Uniform weight -G mu e_z (G = mu g l_ec^3 / B in scene units)."""

    G: float
    m: np.ndarray
    name: str = "weight"

    def energy(self, q: np.ndarray) -> float:
        return float(self.G * np.dot(self.m, q[:, 1]))


@dataclass(frozen=True)
class Drag:
    """Viscous drag -c x_t per unit length (dissipative, no potential)."""

    c: float
    name: str = "drag"

    def energy(self, q: np.ndarray) -> float:
        return 0.0


@dataclass(frozen=True)
class Support:
    """Rigid support z >= 0, inelastic impulse-based contact (no potential)."""

    name: str = "support"

    def energy(self, q: np.ndarray) -> float:
        return 0.0


class Capillary:
    """Capillary energy gamma_hat * lambda of the quasi-static drop, pinned at S1, S2.

    Parameters
    ----------
    S1, S2 : float
        Contact points (arc lengths, l_ec).
    A : float
        Liquid area (l_ec^2).
    ds : float
        Segment length (l_ec).
    """

    name = "capillary"

    def __init__(self, S1: float, S2: float, A: float, ds: float):
        self.S1, self.S2, self.A, self.ds = float(S1), float(S2), float(A), float(ds)

    def energy(self, q: np.ndarray) -> float:
        return float(dropmod._energy(q, self.ds, self.S1, self.S2, self.A))

    def add_gradient(self, q: np.ndarray, G: np.ndarray) -> float:
        """G += d(lambda)/dq (shape (N+1, 2)); returns lambda."""
        return dropmod._add_gradient(q, self.ds, self.S1, self.S2, self.A, 1.0, G)

    def geometry(self, q: np.ndarray) -> dropmod.DropGeometry:
        return dropmod.drop_geometry(q, self.S1, self.S2, self.A, ds=self.ds)

    def contact_points(self, q: np.ndarray) -> np.ndarray:
        """x(S1), x(S2), shape (2, 2)."""
        g = dropmod._geom(q, self.ds, self.S1, self.S2, self.A)
        return np.array([[g[4], g[5]], [g[6], g[7]]])

    def chord(self, q: np.ndarray) -> float:
        return float(dropmod._geom(q, self.ds, self.S1, self.S2, self.A)[10])


def lumped_masses(n_seg: int, ds: float) -> np.ndarray:
    """Node masses (mu = 1): ds inside, ds / 2 at the ends, shape (N+1,)."""
    m = np.full(n_seg + 1, ds)
    m[0] = m[-1] = 0.5 * ds
    return m


def build(scene) -> list:
    """The components the scene names (and only those)."""
    ds = scene.strip.ds
    out = []
    if scene.forces.gravity > 0:
        out.append(Weight(scene.forces.gravity, lumped_masses(scene.strip.segments, ds)))
    if scene.forces.support:
        out.append(Support())
    if scene.forces.drag > 0:
        out.append(Drag(scene.forces.drag))
    if scene.drop is not None:
        s1, s2 = scene.wet_zone()
        out.append(Capillary(s1, s2, scene.drop.area, ds))
    return out


def angle_swept(q: np.ndarray, center: np.ndarray) -> float:
    """Total signed angle swept by the polyline q (N+1, 2) as seen from center (radians)."""
    d = q - center
    a, b = d[:-1], d[1:]
    return float(np.sum(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))))


__all__ = ["Force", "Weight", "Drag", "Support", "Capillary", "build", "lumped_masses", "angle_swept"]
