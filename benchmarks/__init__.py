"""Benchmarks: each module prints its figures, writes JSON with --json, and exposes a bench_* function."""
