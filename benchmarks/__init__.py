"""Benchmarks printed by `make bench`: figures next to a stated baseline, never pass/fail unit tests."""
