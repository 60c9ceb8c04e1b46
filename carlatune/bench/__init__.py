"""Benchmarks: each prints tables of measured numbers (and ``--json``), seeds fixed.

Each benchmark is a click command in a module of its own, found by name in ``BENCHES`` and
imported only when run. Claims about convergence and speed in the docs come from these.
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
