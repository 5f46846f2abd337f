"""Benchmark scripts (spec: shared/spec/benchmarks.md); results go to BENCHMARKS.md."""
