"""Benchmarks (``v2v bench NAME``): speed targets live here, not in timed tests."""
