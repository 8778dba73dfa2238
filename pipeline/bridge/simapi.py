"""The simulator's public API as the bridge uses it (docs/api.md, pipeline.sim)."""

from __future__ import annotations

from pipeline.sim import Scene, simulate, write_outputs

__all__ = ["Scene", "simulate", "write_outputs"]
