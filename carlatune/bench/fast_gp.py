"""scikit-optimize's GP with a cheaper predictive standard deviation (GP-BO of bench peers).

Imports scikit-optimize: import it only where the ``peers`` extra is installed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from skopt.learning import GaussianProcessRegressor


class FastStdGP(GaussianProcessRegressor):
    """skopt's GP, the variance of ``predict(X, return_std=True)`` taken by a matrix
    product. skopt's three-operand ``einsum`` there is an unblocked loop over points x
    trials x trials: at 300 trials it was most of a GP-BO step. Same numbers otherwise."""

    def predict(self, X: Any, return_std: bool = False, return_cov: bool = False,
                return_mean_grad: bool = False, return_std_grad: bool = False) -> Any:
        if not return_std or return_cov or return_mean_grad or return_std_grad or \
                not hasattr(self, "K_inv_"):
            return super().predict(X, return_std=return_std, return_cov=return_cov,
                                   return_mean_grad=return_mean_grad,
                                   return_std_grad=return_std_grad)
        k_trans = self.kernel_(X, self.X_train_)
        mean = k_trans.dot(self.alpha_) * self.y_train_std_ + self.y_train_mean_
        var = self.kernel_.diag(X) - np.einsum("ij,ij->i", k_trans @ self.K_inv_, k_trans)
        # skopt sets a variance below zero (rounding) to zero as well
        return mean, np.sqrt(np.maximum(var, 0.0) * self.y_train_std_ ** 2)


__all__ = ["FastStdGP"]
