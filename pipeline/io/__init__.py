"""Readers and writers for high-speed recordings, and their metadata (see docs/io.md).

>>> from pipeline.io import open_recording, write_recording, load_metadata
"""

from pipeline.io.base import BaseRecording, Recording
from pipeline.io.recording import open_recording, supported_inputs, write_recording

__all__ = ["Recording", "BaseRecording", "open_recording", "write_recording", "supported_inputs",
           "load_metadata", "RecordingMeta", "META_KEYS", "sidecar_path", "read_sidecar"]


def __getattr__(name):
    if name in ("load_metadata", "RecordingMeta", "META_KEYS", "sidecar_path", "read_sidecar"):
        from pipeline.io import metadata
        return getattr(metadata, name)
    raise AttributeError(name)
