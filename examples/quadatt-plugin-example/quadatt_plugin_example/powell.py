"""scipy's Powell method as a quad-att-env optimizer, through ``optimizers.from_minimize``."""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

import optimizers


def powell_minimize(fun, bounds, budget, seed):
    """scipy-style: minimise ``fun`` within ``bounds`` with at most ``budget`` evaluations,
    from a random start drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    x0 = np.array([rng.uniform(lo, hi) for lo, hi in bounds])
    return minimize(fun, x0, method="Powell", bounds=bounds,
                    options={"maxfev": budget, "xtol": 1e-6, "ftol": 1e-9})


#: the factory (dim, budget, seed, **params) -> Optimizer the entry point names
powell = optimizers.from_minimize(powell_minimize, name="scipy-powell")
