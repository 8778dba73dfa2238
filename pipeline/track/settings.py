"""Parameters of the measurement stage, in one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.errors import ParameterError


@dataclass(frozen=True)
class TrackSettings:
    """Settings of the tracker (all lengths in pixels).

    Parameters
    ----------
    n_rays : int
        Rays cast from the drop's rough centre to find its sub-pixel edge.
    ray_step_px : float
        Sampling step along a ray.
    circle_iterations : int
        Rounds of (edge search from the current centre, circle fit).
    outlier_sigma : float
        Edge points farther than this many robust standard deviations from the
        fitted circle are rejected.
    node_spacing_px : float
        Arc-length spacing of the strip centreline's nodes.
    strip_iterations : int
        Rounds of (normal profiles, update, reparametrisation) per frame.
    search_px : float
        Half-width of the normal search window beyond the strip's half thickness.
    smooth_nodes : float
        Gaussian smoothing (in nodes) of the normal displacement field.
    contact_offsets_px : tuple of float
        Offsets beyond the strip's wet face at which the drop's outline is
        probed; the contact line is the outline extrapolated to the face.
    output_spacing_mm : float or None
        Arc-length spacing of centerline.csv; None: the node spacing.
    smooth_spreading : int
        Window (frames) of the moving median applied to Delta(t) before the
        first local maximum is picked.
    final_frames : int
        Last frames used to decide the final state (the median of their
        encapsulation, :mod:`pipeline.geometry`, against its threshold).
    """

    n_rays: int = 128
    ray_step_px: float = 0.25
    circle_iterations: int = 2
    outlier_sigma: float = 3.0
    node_spacing_px: float = 2.0
    strip_iterations: int = 2
    search_px: float = 6.0
    smooth_nodes: float = 1.0
    contact_offsets_px: tuple = (1.5, 2.5, 3.5)
    output_spacing_mm: float | None = None
    smooth_spreading: int = 5
    final_frames: int = 3

    def __post_init__(self):
        def bad(name, why):
            raise ParameterError(f"TrackSettings.{name} = {getattr(self, name)!r}: {why}")

        if not (isinstance(self.n_rays, int) and 12 <= self.n_rays <= 4096):
            bad("n_rays", "should be an integer in [12, 4096]")
        if not (0.02 <= self.ray_step_px <= 1.0):
            bad("ray_step_px", "should be in [0.02, 1] px")
        if not (isinstance(self.circle_iterations, int) and 1 <= self.circle_iterations <= 10):
            bad("circle_iterations", "should be an integer in [1, 10]")
        if not (1.5 <= self.outlier_sigma <= 20):
            bad("outlier_sigma", "should be in [1.5, 20]")
        if not (0.25 <= self.node_spacing_px <= 10):
            bad("node_spacing_px", "should be in [0.25, 10] px")
        if not (isinstance(self.strip_iterations, int) and 1 <= self.strip_iterations <= 10):
            bad("strip_iterations", "should be an integer in [1, 10]")
        if not (1 <= self.search_px <= 100):
            bad("search_px", "should be in [1, 100] px")
        if not (0 <= self.smooth_nodes <= 50):
            bad("smooth_nodes", "should be in [0, 50] nodes")
        offs = tuple(self.contact_offsets_px)
        if len(offs) < 1 or any(not (0 < o < 50) for o in offs) or list(offs) != sorted(set(offs)):
            bad("contact_offsets_px", "should be increasing positive offsets below 50 px")
        object.__setattr__(self, "contact_offsets_px", offs)
        if self.output_spacing_mm is not None and not (self.output_spacing_mm > 0):
            bad("output_spacing_mm", "should be positive or None")
        if not (isinstance(self.smooth_spreading, int) and 1 <= self.smooth_spreading <= 51):
            bad("smooth_spreading", "should be an integer in [1, 51]")
        if not (isinstance(self.final_frames, int) and 1 <= self.final_frames <= 100):
            bad("final_frames", "should be an integer in [1, 100]")
