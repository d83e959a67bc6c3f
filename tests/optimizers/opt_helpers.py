"""Helpers for the optimizers tests: analytic functions, budgets, a run recorder.

Imported by the test_opt_* files as ``tests.optimizers.opt_helpers``.
"""

from __future__ import annotations

import numpy as np

DIM = 12
RL_NAMES = {"ppo", "sac", "td3"}
#: slow per evaluation (a learner or a surrogate model per ask): small test budgets
SLOW_NAMES = RL_NAMES | {"ng:NGOpt", "optuna:tpe", "optuna:cmaes"}
SHIFT = np.linspace(0.2, 0.8, DIM)   # optimum of the shifted sphere, spread over the cube


def sphere(X):
    return np.sum((np.asarray(X) - 0.5) ** 2, axis=1)


def shifted_sphere(X):
    return np.sum((np.asarray(X) - SHIFT) ** 2, axis=1)


def rosenbrock(X):
    Z = 4.0 * np.asarray(X) - 2.0          # cube -> [-2, 2]^d, optimum at u = 0.75
    return np.sum(100.0 * (Z[:, 1:] - Z[:, :-1] ** 2) ** 2 + (1.0 - Z[:, :-1]) ** 2, axis=1)


FUNCTIONS = {"sphere": sphere, "shifted_sphere": shifted_sphere, "rosenbrock": rosenbrock}


def budget_for(name: str) -> int:
    """Not a multiple of any natural batch; small for the slow ones (RL agents, surrogate
    models); the Gaussian process refits on every ask (~2 s each), so its budget covers the
    random start-up trials and one model-based trial."""
    if name == "optuna:gp":
        return 11
    return 67 if name in SLOW_NAMES or is_peer(name) else 301


def is_peer(name: str) -> bool:
    return name.startswith(("ng:", "optuna:"))


def run(opt, f, n_evals_max=None):
    """Drive ``opt`` with ``f`` (unit cube); return the list of asked batches (copies)."""
    asks = []
    while not opt.stop() and (n_evals_max is None or opt.n_evals < n_evals_max):
        U = opt.ask()
        asks.append(np.array(U))
        opt.tell(U, f(U))
    return asks

