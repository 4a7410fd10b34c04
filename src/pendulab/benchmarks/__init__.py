"""Benchmark workloads and the baselines they are compared against (see ``pendulab bench``)."""
