"""Subcommands of the bridge stage (placeholder until the stage lands)."""

from __future__ import annotations

from pipeline.errors import PipelineError


def _todo(args) -> int:
    raise PipelineError(f"'pipeline {args.command}' is not implemented yet")


def register(sub) -> None:
    for name in ("run", "demo", "sweep"):
        p = sub.add_parser(name, help=f"{name} (not implemented yet)")
        p.set_defaults(func=_todo)
