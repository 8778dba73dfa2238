"""Experiment -> scene, comparison, batch runs (see docs/bridge.md)."""
