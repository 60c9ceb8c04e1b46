"""Benchmarks: each prints tables of measured numbers (and ``--json``), seeds fixed.

Each benchmark is a click command in a module of its own, found by name in ``BENCHES`` and
imported only when run. Claims about convergence and speed in the docs come from these.
What only the benchmarks use lives here too: the thesis's test functions
(:mod:`~carlatune.bench.testfunctions`), each plant's known optimum
(:mod:`~carlatune.bench.references`), Howell's CARLA on a grid
(:mod:`~carlatune.bench.grid_reference`), an episode on a bare plant
(:mod:`~carlatune.bench.episode`). Nothing outside this package imports any of it;
``carlatune bench`` reads only ``BENCHES`` (tests/test_bench_boundary.py).
"""

from __future__ import annotations

# name -> (module, one-line description)
BENCHES: dict[str, tuple[str, str]] = {
    "learners": ("carlatune.bench.learners", "CARLA variants, ESCARLA and baselines on the "
                 "thesis test functions; speed of the mixture form"),
    "loops": ("carlatune.bench.loops", "Generic process loops tuned at 20, 50, 100 trials, "
              "against the optimum of their criterion, the best rule and the baseline"),
    "machines": ("carlatune.bench.machines", "Dry runs of every simulated machine over seeds"),
    "io": ("carlatune.bench.io", "Sampling rate and jitter over Modbus TCP on loopback"),
    "peers": ("carlatune.bench.peers", "The default learner against Optuna and CMA-ES"),
    "plants": ("carlatune.bench.plants", "Steps per second of every simulated plant, bare "
               "and through the driver"),
    "startup": ("carlatune.bench.startup", "Start-up of --help and of a refused profile name, "
                "against python -c pass"),
}
