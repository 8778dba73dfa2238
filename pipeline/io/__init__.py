"""Readers for high-speed recordings and their metadata (see docs/io.md)."""
