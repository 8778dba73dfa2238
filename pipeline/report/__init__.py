"""Figures and the self-contained HTML report (docs/bridge.md "Report")."""

from pipeline.report.build import write_report

__all__ = ["write_report"]
