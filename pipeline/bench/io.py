"""`pipeline bench io`: decode rates of every reader (see pipeline.io.bench)."""

from pipeline.io.bench import main

__all__ = ["main"]
