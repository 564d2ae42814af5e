"""Benchmarks: commands that print JSON, each measuring its baseline in the same run."""
