"""Benchmarks; each writes its results under reports/bench/."""
