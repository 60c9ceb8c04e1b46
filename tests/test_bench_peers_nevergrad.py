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



def test_pycma_is_given_a_seed_where_nevergrad_gives_none() -> None:
    """nevergrad's CmaFmin2 (NGOpt's pick without noise in three dimensions at 300 trials)
    calls ``cma.fmin`` without a seed, and pycma then seeds numpy's global generator from
    the clock: inside the peer's calls it gets one from the peer's seed."""
    import cma

    from carlatune.bench.peers_nevergrad_gp import _pycma_seeded

    plain, given = cma.fmin, []
    cma.fmin = lambda *a, options=None, **k: given.append(options)
    try:
        with _pycma_seeded(iter([11, 12])):
            cma.fmin(None, x0=[0.5], sigma0=0.2, options={"maxfevals": 3})
            cma.fmin(None, x0=[0.5], sigma0=0.2, options={"seed": 7})
            cma.fmin(None, x0=[0.5], sigma0=0.2)
        assert given == [{"maxfevals": 3, "seed": 11}, {"seed": 7}, {"seed": 12}]
    finally:
        cma.fmin = plain
    assert cma.fmin is plain


def test_a_nevergrad_peer_leaves_numpys_global_generator_alone() -> None:
    """nevergrad draws from numpy's global generator (child parameters' generators, pycma in
    a thread of its own): the peer's calls draw from a state of its own, so the generator
    is where other code left it, and the peer's run does not depend on where that was."""
    import nevergrad  # noqa: F401  (importing it draws from the generator, once)
    import numpy as np

    from carlatune.bench.peers_nevergrad_gp import NevergradPeer

    def run(global_seed: int) -> tuple[str, list[list[float]], bool]:
        # no assertion in here: a failing one would keep the peer, and with it nevergrad's
        # waiting threads, alive until the interpreter's exit, which then waits for them
        np.random.seed(global_seed)
        outside = np.random.get_state(legacy=False)["state"]["key"].copy()
        peer = NevergradPeer("NGOpt", 3, 0, [0.2] * 3, 300, noisy=False)
        asked = []
        for _ in range(40):
            x = peer.ask()
            peer.tell(x, -sum((v - 0.6) ** 2 for v in x))
            asked.append(x)
        left = bool((np.random.get_state(legacy=False)["state"]["key"] == outside).all())
        return peer.picked(), asked, left

    picked, first, left = run(1)
    assert "CmaFmin2" in picked      # pycma's fmin, in nevergrad's thread
    assert left
    _, second, left = run(2)
    assert left and second == first
