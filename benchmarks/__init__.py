"""Benchmark scripts and the scripts that turn checked-in records into tables and
figures (see README.md); what they measure and the latest numbers are in BENCHMARKS.md."""
