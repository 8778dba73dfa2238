"""Measurements from recordings: drop, contact lines, strip centreline (see docs/track.md)."""
