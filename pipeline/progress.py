"""Progress reporting for long work (frames tracked, simulation time reached).

A thin wrapper over tqdm writing to stderr.  Bars appear only for work that
lasts longer than ``delay`` seconds and only when stderr is a terminal or
``PIPELINE_PROGRESS=1`` is set; ``PIPELINE_PROGRESS=0`` silences them.
"""

from __future__ import annotations

import os
import sys

from tqdm.auto import tqdm


def _enabled() -> bool:
    env = os.environ.get("PIPELINE_PROGRESS")
    if env is not None:
        return env not in ("0", "", "false", "no")
    return sys.stderr.isatty()


def progress(total: float | None = None, desc: str = "", unit: str = "it", delay: float = 1.0, **kw) -> tqdm:
    """Return a tqdm bar (disabled when progress output is off).

    Parameters
    ----------
    total : float, optional
        Total amount of work (frames, or simulated time for a simulation).
    desc : str
        Short label, e.g. ``"track drop07"`` or ``"simulate fig5"``.
    unit : str
        Unit of ``total`` (``"frame"``, ``"tau"``).
    delay : float
        Seconds before the bar is shown; short work shows nothing.
    """
    return tqdm(total=total, desc=desc, unit=unit, delay=delay, file=sys.stderr,
                disable=not _enabled(), leave=False, dynamic_ncols=True, **kw)
