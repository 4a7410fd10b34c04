"""Benchmarks behind ``pendulab bench``: the workloads W1-W4 (:mod:`.suite`), model load and rollout times
(:mod:`.loading`), the cold derivation of a user's mechanism by its size (:mod:`.derivation`), the
hand-written limit kernel (:mod:`.limit`) and the baselines (:mod:`.baselines`: student code,
python-control, MuJoCo). For maintainers: the record of each release's ``pendulab bench --json`` (``record/``) and
its plot (:mod:`.history`), and the experiments' loops timed and saved to compare two versions bit for bit
(:mod:`.experiment_loops`). Each runs with ``python -m pendulab.benchmarks.NAME``."""
