"""The project's error types.

Every error a user can cause (bad file, bad parameter, impossible scene, a
recording without a drop) is raised as :class:`PipelineError` or a subclass,
with a message that names the input and says what is wrong.  The command line
prints that message on one line and exits non-zero; anything else is a bug.
"""

from __future__ import annotations


class PipelineError(ValueError):
    """A problem with the user's input, reported as one clear line.

    Parameters
    ----------
    message : str
        What is wrong and, where possible, what to do about it.
    source : str, optional
        The input concerned (a file path, a scene name, a manifest row id).
        When given, the message is prefixed with it.
    """

    def __init__(self, message: str, source: str | None = None):
        self.source = source
        self.detail = message
        super().__init__(f"{source}: {message}" if source else message)


class InputError(PipelineError):
    """A missing, unreadable, corrupt or wrongly formatted input file."""


class ParameterError(PipelineError):
    """Impossible or inconsistent parameters (a scene, a setting, metadata)."""


class MeasurementError(PipelineError):
    """The input was read but the measurement cannot be made (no drop, no strip)."""


class SimulationError(PipelineError):
    """A simulation that diverged or whose solve failed; names scene and time."""
