"""Shared test fixtures and paths."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REAL_DATA = SHARED / "data" / "real"
CHECK_CONTRACT = SHARED / "tools" / "check_contract.py"

os.environ.setdefault("PIPELINE_PROGRESS", "0")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def real_data() -> Path:
    """Folder of the real recordings in ../shared (read-only, never copied)."""
    if not REAL_DATA.is_dir():
        pytest.fail(f"real recordings not found at {REAL_DATA}; tests need ../shared beside the repository")
    return REAL_DATA
