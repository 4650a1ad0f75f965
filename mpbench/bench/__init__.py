"""Benchmarks that measure, never gate; each writes its figures and environment under results/."""
