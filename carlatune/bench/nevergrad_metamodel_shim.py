"""A shim for nevergrad's ``MetaModel`` under numpy 2.4, applied only around the asks of the
noise-free NGOpt peer (:mod:`carlatune.bench.peers_nevergrad_gp`).

Told noise-free, NGOpt (nevergrad 1.0.12) picks ``MetaModel`` at 100 trials in one
dimension and at 300 in two or three. Every 13th ask or so, once the archive holds enough
points, it fits a quadratic to the best ones (``metamodel.learn_on_k_best``) and minimizes
that fit with Powell over ``float(model.predict(...))``: a float of a one-element array.
numpy deprecated that conversion in 1.25 (nevergrad issue #1612 reported the warning) and
numpy 2.4 refuses it with a ``TypeError``, which ``MetaModel`` does not catch (it catches
only its own ``MetaModelFailure``), so the whole run fails at the first metamodel step.

The shim gives ``nevergrad.optimization.metamodel`` a module-level ``float`` that converts
a one-element array as numpy before 2.4 did, and anything else with the built-in: only the
name lookups inside that one module change (its only ``float(`` call is the one above), so
the other nevergrad optimizers, the noisy NGOpt and OnePlusOne columns included, are not
touched, and NGOpt still picks what it picks. It is installed only where numpy refuses the
conversion (:func:`needed`); ``tests/test_bench_peers_ngopt_nf.py`` checks that the
unshimmed metamodel still fails here, and skips when a nevergrad or numpy release no
longer needs it, so the shim can then be dropped.
"""

from __future__ import annotations

import builtins
import contextlib
import functools
from collections.abc import Iterator
from typing import Any

import numpy as np

#: the nevergrad release whose metamodel the shim is for
NEVERGRAD_VERSION = "1.0.12"
_NAME = "float"


@functools.cache
def needed() -> bool:
    """Whether this numpy refuses a float of a one-element array (numpy 2.4 and later)."""
    try:
        builtins.float(np.ones(1))
    except TypeError:
        return True
    return False


def scalar_float(x: Any) -> float:
    """``float(x)``, a one-element array included (as numpy before 2.4 converted it)."""
    if isinstance(x, np.ndarray) and x.size == 1:
        return builtins.float(x.reshape(()))
    return builtins.float(x)


@contextlib.contextmanager
def metamodel_float() -> Iterator[None]:
    """Within the block, nevergrad's metamodel module converts with :func:`scalar_float`.

    Not re-entrant across threads (a module attribute); the bench's workers are processes,
    each asking one optimizer at a time."""
    if not needed():
        yield
        return
    from nevergrad.optimization import metamodel

    had = _NAME in vars(metamodel)
    before = vars(metamodel).get(_NAME)
    setattr(metamodel, _NAME, scalar_float)
    try:
        yield
    finally:
        if had:
            setattr(metamodel, _NAME, before)
        else:
            delattr(metamodel, _NAME)


__all__ = ["NEVERGRAD_VERSION", "metamodel_float", "needed", "scalar_float"]
