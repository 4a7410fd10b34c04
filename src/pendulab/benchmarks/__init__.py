"""Benchmarks behind ``pendulab bench``: the workloads W1-W4 (:mod:`.suite`), model load and rollout times
(:mod:`.loading`), the hand-written limit kernel (:mod:`.limit`) and the baselines (:mod:`.baselines`:
student code, python-control, MuJoCo)."""
