"""Measurements from recordings: drop, contact lines, strip centreline (see docs/track.md).

>>> from pipeline.track import track_recording, TrackSettings
"""

from pipeline.track.settings import TrackSettings
from pipeline.track.tracker import TrackResult, track_frames, track_recording

__all__ = ["TrackSettings", "TrackResult", "track_recording", "track_frames"]
