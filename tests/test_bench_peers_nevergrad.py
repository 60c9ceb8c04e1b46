"""A nevergrad peer of ``bench peers`` gives the same numbers whatever its worker process
ran before it (carlatune/bench/peers_nevergrad_gp.py, ``_cma_configs_kept``)."""

from __future__ import annotations

import pytest

from carlatune.bench import peers
from carlatune.bench.peers import ProblemRef, run_peer

pytestmark = pytest.mark.skipif(not peers.peers_available()["NGOpt"],
                                reason="nevergrad is not installed (the peers extra)")


def test_a_one_parameter_ngopt_run_leaves_the_next_runs_alone() -> None:
    from nevergrad.optimization import optimizerlib

    two = ProblemRef("random", "rho12", 0, 1, 0)     # two parameters
    one = ProblemRef("fixed", "rho1")                # one: nevergrad's CMA-ES runs fcmaes
    first = run_peer("NGOpt", two, 0, (20, 40))
    run_peer("NGOpt", one, 0, (20, 40))
    # nevergrad's module-wide configuration is as it was, and so are the two-parameter
    # run's numbers (they were not: its CMA-ES ran fcmaes after the one-parameter run)
    assert optimizerlib.DiagonalCMA.fcmaes is False
    assert run_peer("NGOpt", two, 0, (20, 40)) == first


def test_cobylas_warnings_from_nevergrads_thread_are_held_back() -> None:
    import threading
    import warnings

    from carlatune.bench.peers_nevergrad_gp import NevergradPeer

    NevergradPeer("NGOpt", 2, 0, [0.5, 0.5], 50, noisy=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        # as nevergrad's thread runs scipy's COBYLA: between two of the peer's calls
        NevergradPeer("NGOpt", 2, 1, None, 50, noisy=False)
        thread = threading.Thread(target=lambda: [
            warnings.warn("COBYLA: Invalid RHOEND; it should be a positive number",
                          UserWarning, stacklevel=1),
            warnings.warn("COBYLA: Invalid MAXFUN; it should be at least num_vars + 2",
                          UserWarning, stacklevel=1),
            warnings.warn("COBYLA: something else", UserWarning, stacklevel=1)])
        thread.start()
        thread.join()
    assert [str(w.message) for w in caught] == ["COBYLA: something else"]
