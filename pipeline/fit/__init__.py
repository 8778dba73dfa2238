"""The spreading law (Delta - Delta0_k)/2R = a We^n (see docs/fit.md).

Public API (docs/api.md)::

    from pipeline.fit import fit_spreading_law, load_fit, FitResult, FitSettings
"""

from pipeline.fit.api import fit_spreading_law
from pipeline.fit.estimate import FitSettings
from pipeline.fit.result import FitResult, load_fit

__all__ = ["fit_spreading_law", "load_fit", "FitResult", "FitSettings"]
