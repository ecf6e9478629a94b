"""Benchmarks (not tests), each runnable with `python -m auxdistill.bench.<name>`."""
