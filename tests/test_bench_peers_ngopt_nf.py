"""The NGOpt-nf column of ``bench peers`` (NGOpt told noise-free) and the metamodel shim its
asks run under (carlatune/bench/nevergrad_metamodel_shim.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from carlatune.bench import nevergrad_metamodel_shim as shim
from carlatune.bench import peers
from carlatune.bench.peers import ProblemRef
from carlatune.bench.peers_nevergrad_gp import NevergradPeer, make_peer
from carlatune.cli import main

pytestmark = pytest.mark.skipif(not peers.peers_available()["NGOpt-nf"],
                                reason="nevergrad or scikit-learn is not installed "
                                "(the peers extra)")


def _quadratic(x: Any) -> float:
    return float(np.sum((np.asarray(x) - 0.7) ** 2))


def test_the_unshimmed_metamodel_still_fails_on_this_numpy() -> None:
    import nevergrad as ng

    if not shim.needed():
        pytest.skip("this numpy converts a one-element array to float: no shim needed")
    param = ng.p.Array(init=np.full(1, 0.3), lower=0.0, upper=1.0)
    param.random_state = np.random.RandomState(0)
    opt = ng.optimizers.registry["NGOpt"](parametrization=param, budget=100, num_workers=1)
    assert opt.optim.name == "MetaModel"
    asked = 0
    try:
        while asked < 100:
            cand = opt.ask()
            asked += 1
            opt.tell(cand, _quadratic(cand.value))
    except TypeError as exc:
        assert "0-dimensional" in str(exc)
        # the metamodel's first step, once the archive holds enough points
        assert asked < 30
        return
    pytest.skip(f"nevergrad {ng.__version__} (the shim is for {shim.NEVERGRAD_VERSION}) "
                "no longer fails here: the shim can go")


def test_noise_free_ngopt_runs_its_metamodel_under_the_shim(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from nevergrad.optimization import metamodel, optimizerlib

    learned: list[str] = []
    real_learn = optimizerlib.learn_on_k_best

    def counted_learn(*args: Any, **kwargs: Any) -> Any:
        try:
            out = real_learn(*args, **kwargs)
        except metamodel.MetaModelFailure:
            learned.append("failure")
            raise
        learned.append("point")
        return out

    arrays: list[int] = []
    real_float = shim.scalar_float

    def counted_float(x: Any) -> float:
        if isinstance(x, np.ndarray) and x.ndim > 0:
            arrays.append(x.size)
        return real_float(x)

    monkeypatch.setattr(optimizerlib, "learn_on_k_best", counted_learn)
    monkeypatch.setattr(shim, "scalar_float", counted_float)
    peer = make_peer("NGOpt-nf", 1, 0, [0.3], 100)
    assert isinstance(peer, NevergradPeer) and not peer.noisy
    assert peer.picked() == "MetaModel"
    for _ in range(100):
        x = peer.ask()
        assert 0.0 <= x[0] <= 1.0
        peer.tell(x, -_quadratic(x))
        # outside an ask the metamodel module reads the built-in float again
        assert "float" not in vars(metamodel)
    # the metamodel proposed points, through one-element arrays the shim converted
    assert "point" in learned
    if shim.needed():
        assert arrays and set(arrays) == {1}
    assert peer.recommend() == pytest.approx([0.7], abs=1e-3)


def test_the_noisy_columns_run_unshimmed(monkeypatch: pytest.MonkeyPatch) -> None:
    entered: list[bool] = []
    real = shim.metamodel_float

    def counted() -> Any:
        entered.append(True)
        return real()

    monkeypatch.setattr(shim, "metamodel_float", counted)
    for label in ("NGOpt", "OnePlusOne"):
        peer = make_peer(label, 2, 0, None, 10)
        assert isinstance(peer, NevergradPeer) and peer.noisy
        peer.tell(peer.ask(), 0.0)
    assert entered == []
    make_peer("NGOpt-nf", 2, 0, None, 10).ask()
    assert entered == [True, True]      # building the optimizer, and the ask


def test_scalar_float_converts_one_element_arrays_only() -> None:
    assert shim.scalar_float(np.array([2.5])) == 2.5
    assert shim.scalar_float(np.array([[1.5]])) == 1.5
    assert shim.scalar_float(3) == 3.0
    with pytest.raises(TypeError):
        shim.scalar_float(np.array([1.0, 2.0]))


@pytest.mark.parametrize(("dim", "budget", "picked"), [
    (1, 50, "Cobyla"), (1, 100, "MetaModel"), (2, 100, "Cobyla"),
    (2, 300, "MetaModel"), (3, 100, "Cobyla")])
def test_what_ngopt_picks_told_noise_free(dim: int, budget: int, picked: str) -> None:
    # the choices docs/performance.md reports for the column (nevergrad 1.0.12)
    peer = make_peer("NGOpt-nf", dim, 0, None, budget)
    assert isinstance(peer, NevergradPeer) and peer.picked().startswith(picked)


@pytest.mark.parametrize(("ref", "budget"), [
    (ProblemRef("fixed", "rho1"), 100), (ProblemRef("random", "rho12", 0, 1, 0), 300)])
def test_same_seed_same_run(ref: ProblemRef, budget: int) -> None:
    # 1-D at 100 and 2-D at 300 trials: the budgets where NGOpt picks the metamodel
    first = peers.run_peer("NGOpt-nf", ref, 4, (budget,))
    second = peers.run_peer("NGOpt-nf", ref, 4, (budget,))
    assert first["scores"] == second["scores"]
    assert first["recommended"] == second["recommended"]
    other = peers.run_peer("NGOpt-nf", ref, 5, (budget,))
    assert other["scores"] != first["scores"]


def test_the_column_is_in_the_quick_run() -> None:
    res: Any = CliRunner().invoke(main, ["bench", "peers", "--quick", "--jobs", "1",
                                         "--skip-missing", "--only", "rho2",
                                         "--only", "double-integrator"])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    heads = [line for line in lines if line.startswith("problem ")]
    assert len(heads) == 2 and all(" NGOpt-nf " in h for h in heads)
    # the cells are left-aligned under their heads (each table sized to its own cells):
    # NGOpt-nf's ends where the next head starts
    rows = 0
    head = ""
    for line in lines:
        if line.startswith("problem "):
            head = line
        elif head and line.strip().startswith(("rho2 ", "double-integrator ")):
            start, end = head.index(" NGOpt-nf ") + 1, head.index(" OnePlusOne ") + 1
            cumulative, ratio, slash, final = line[start:end].split()
            assert 0.0 <= float(cumulative) <= 40 and ratio.startswith("(") and slash == "/"
            assert 0.0 <= float(final) <= 1.0
            rows += 1
        elif not line.strip():
            head = ""
    assert rows == 4   # two problems, two budgets
