"""Synthetic recordings with ground truth (see docs/synth.md)."""
