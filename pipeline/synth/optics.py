"""How the camera sees the scene: lighting, blur, noise, depth, compression."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from pipeline.errors import ParameterError

LIGHTINGS = ("backlit", "frontlit")
SUPPORTS = ("dark", "reflective", "none")

#: Default grey levels (fractions of the full range) by lighting; ``None`` fields of
#: :class:`Optics` take these.
_DEFAULTS = {
    "backlit": dict(background_level=0.8, drop_level=0.08, spot_level=0.7, strip_level=0.12, support_level=0.3),
    "frontlit": dict(background_level=0.08, drop_level=0.3, spot_level=0.95, strip_level=0.45,
                     support_level=0.2),
}


@dataclass(frozen=True)
class Optics:
    """Imaging parameters of a synthetic recording (frozen; validated when built).

    Grey levels are fractions of the full range (0 black, 1 saturation) at the
    image centre before noise; ``None`` takes the lighting's default.

    Attributes
    ----------
    lighting : {"backlit", "frontlit"}
        Backlit: bright background, dark drop with a bright central refraction
        spot, dark strip.  Front-lit: dark background, grey drop with a
        specular highlight (upper left), strip lighter than the background.
    background_level, drop_level, strip_level, support_level : float or None
        Grey levels of the background, the drop's body (its rim), the strip and
        the support.
    spot_level : float or None
        Peak level of the refraction spot (backlit) or the specular highlight (front-lit).
    spot_size : float
        Gaussian sigma of the spot, as a fraction of the drop's equivalent radius.
    rim_level : float or None
        Level of a bright rim just inside the drop's free surface, as a clear
        drop front-lit against a dark background shows (the light its surface
        reflects at grazing angles), over a body nearly as dark as the
        background (set ``drop_level`` low); None: no rim.
    rim_width : float
        Width of that rim, as a fraction of the drop's equivalent radius.
    support : {"dark", "reflective", "none"}
        The band below the support surface: uniform, a mirror showing the drop
        and strip reflected, or absent.
    reflectivity : float
        Reflectance of a "reflective" support: the mirror image's levels are the
        scene's times this; its support_level defaults to reflectivity * background_level.
    gradient_x, gradient_y : float
        Relative change of the illumination from one side of the image to the other.
    vignetting : float
        Relative darkening at the image corners (quadratic in the radius).
    texture : float
        A static pattern on the illumination (a grainy diffuser, specks on the
        optics): Gaussian noise smoothed over ``texture_px``, scaled to this
        standard deviation (relative); the same in every frame.  0: none.
    texture_px : float
        The pattern's smoothing (Gaussian sigma, px).
    defocus_px : float
        Sigma of the Gaussian point-spread function, px (0: sharp).
    exposure : float
        Exposure time as a fraction of the frame interval, centred on t = frame / fps;
        moving parts are integrated over it (motion blur). 0: instantaneous.
    noise : float
        Standard deviation of the noise on the background, fraction of the full range.
    shot_fraction : float
        Share of the noise variance at background level that is shot (Poisson)
        noise; the rest is Gaussian read noise.
    bit_depth : {8, 12, 16}
        Output depth: uint8 for 8, uint16 (values < 2**bit_depth) otherwise.
    dust : int
        Number of static dark specks.
    dust_size_px : float
        Typical speck radius (Gaussian sigma), px.
    jpeg_quality : int or None
        Lossy JPEG compression of every frame (8-bit only), 1..100; None: none.
    sharpen : float
        Amount of a camera's edge enhancement, an unsharp mask applied after the
        noise (``I + a (I - G * I)``, G a Gaussian of sigma ``sharpen_px``):
        overshoot inside every edge, undershoot outside, the noise amplified.
        0: none.
    sharpen_px : float
        Sigma of the unsharp mask's Gaussian, px.
    """

    lighting: str = "backlit"
    background_level: float | None = None
    drop_level: float | None = None
    spot_level: float | None = None
    spot_size: float = 0.3
    rim_level: float | None = None
    rim_width: float = 0.06
    strip_level: float | None = None
    support_level: float | None = None
    support: str = "dark"
    reflectivity: float = 0.6
    gradient_x: float = 0.06
    gradient_y: float = 0.03
    vignetting: float = 0.0
    texture: float = 0.0
    texture_px: float = 6.0
    defocus_px: float = 0.6
    exposure: float = 0.25
    noise: float = 0.02
    shot_fraction: float = 0.5
    bit_depth: int = 8
    dust: int = 0
    dust_size_px: float = 1.5
    jpeg_quality: int | None = None
    sharpen: float = 0.0
    sharpen_px: float = 1.5

    def __post_init__(self) -> None:
        src = "synth optics"
        if self.lighting not in LIGHTINGS:
            raise ParameterError(f"lighting must be one of {', '.join(LIGHTINGS)}, got {self.lighting!r}", source=src)
        if self.support not in SUPPORTS:
            raise ParameterError(f"support must be one of {', '.join(SUPPORTS)}, got {self.support!r}", source=src)
        defaults = dict(_DEFAULTS[self.lighting])
        if self.support == "reflective":
            defaults["support_level"] = self.reflectivity * defaults["background_level"] \
                if self.background_level is None else self.reflectivity * self.background_level
        for name, value in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        for name in ("background_level", "drop_level", "spot_level", "strip_level", "support_level"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= 2.0):
                raise ParameterError(f"{name} must be in [0, 2] (fraction of the range), got {v!r}", source=src)
        if self.background_level <= 0:
            raise ParameterError("background_level must be > 0", source=src)
        for name, lo, hi in (("spot_size", 0.0, 2.0), ("defocus_px", 0.0, 50.0), ("exposure", 0.0, 1.0),
                             ("noise", 0.0, 0.5), ("shot_fraction", 0.0, 1.0), ("vignetting", 0.0, 0.9),
                             ("gradient_x", -1.0, 1.0), ("reflectivity", 0.0, 1.0), ("gradient_y", -1.0, 1.0),
                             ("dust_size_px", 0.2, 50.0), ("sharpen", 0.0, 5.0), ("sharpen_px", 0.3, 20.0),
                             ("texture", 0.0, 0.3), ("texture_px", 0.5, 100.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ParameterError(f"{name} must be in [{lo}, {hi}], got {v!r}", source=src)
        if self.rim_level is not None and not (isinstance(self.rim_level, (int, float))
                                               and math.isfinite(self.rim_level) and 0.0 <= self.rim_level <= 2.0):
            raise ParameterError(f"rim_level must be in [0, 2] (fraction of the range) or None, got "
                                 f"{self.rim_level!r}", source=src)
        if not (isinstance(self.rim_width, (int, float)) and math.isfinite(self.rim_width)
                and 0.0 < self.rim_width <= 0.5):
            raise ParameterError(f"rim_width must be in (0, 0.5], got {self.rim_width!r}", source=src)
        if self.spot_size <= 0:
            raise ParameterError("spot_size must be > 0", source=src)
        if self.bit_depth not in (8, 12, 16):
            raise ParameterError(f"bit_depth must be 8, 12 or 16, got {self.bit_depth!r}", source=src)
        if not isinstance(self.dust, int) or self.dust < 0:
            raise ParameterError(f"dust must be a count >= 0, got {self.dust!r}", source=src)
        if self.jpeg_quality is not None:
            if not isinstance(self.jpeg_quality, int) or not (1 <= self.jpeg_quality <= 100):
                raise ParameterError(f"jpeg_quality must be an integer in 1..100, got {self.jpeg_quality!r}",
                                     source=src)
            if self.bit_depth != 8:
                raise ParameterError("jpeg_quality needs bit_depth 8", source=src)

    def replace(self, **changes) -> "Optics":
        """A copy with some fields changed; grey levels left at their defaults follow a new lighting."""
        if "lighting" in changes or "support" in changes:
            base = Optics(lighting=self.lighting, support=self.support)
            for f in fields(self):
                if f.name in _DEFAULTS["backlit"] and f.name not in changes \
                        and getattr(self, f.name) == getattr(base, f.name):
                    changes[f.name] = None
        return replace(self, **changes)

    @property
    def full_scale(self) -> int:
        """Largest code value, 2**bit_depth - 1."""
        return (1 << self.bit_depth) - 1
