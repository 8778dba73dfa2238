"""The command line and the output helpers shared by every stage."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.outputs import atomic_output_dir, write_json


def test_help_lists_every_contract_command(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("track", "fit", "simulate", "equilibria", "run", "demo", "bench"):
        assert cmd in out


def test_pipeline_error_is_one_line_and_exit_2(capsys, tmp_path):
    rc = main(["bench", "no-such-benchmark"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no-such-benchmark" in err[0]


def test_atomic_output_dir_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(InputError):
        with atomic_output_dir(target) as d:
            (d / "half.json").write_text("{")
            raise InputError("corrupt", source="x.avi")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_dir_replaces_only_when_complete(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with atomic_output_dir(target) as d:
        write_json(d / "summary.json", {"a": float("nan"), "b": 1})
        assert (target / "old.txt").exists()
    assert not (target / "old.txt").exists()
    assert json.loads((target / "summary.json").read_text()) == {"a": None, "b": 1}


def test_module_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "pipeline", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("pipeline ")


def test_written_files_are_readable_by_others(tmp_path):
    from pipeline.outputs import write_text
    write_text(tmp_path / "a.md", "x")
    write_json(tmp_path / "b.json", {})
    with atomic_output_dir(tmp_path / "d"):
        pass
    for p in (tmp_path / "a.md", tmp_path / "b.json", tmp_path / "d"):
        assert p.stat().st_mode & 0o044 == 0o044, p
