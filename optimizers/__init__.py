"""Generic ask/tell black-box search over a box (searched as the unit cube).

Knows nothing of quadrotors: never imports ``quad_att_env`` or ``experiments``.

>>> import optimizers
>>> opt = optimizers.make("cmaes", dim=3, budget=50, seed=1)
>>> res = optimizers.minimize(lambda X: ((X - 0.3) ** 2).sum(axis=1), opt)
>>> res.n_evals
50

``import optimizers`` loads nothing else (PEP 562): each public name imports its module on
first access. The registry (:mod:`optimizers.registry`, with the built-in optimizers of
:mod:`optimizers._builtin`) is imported on the first ``available()``, ``make()``, ``spec()``
or ``register()``, and the installed plug-ins are read then. So a module that needs only the
box map (:mod:`optimizers.box`) loads no registry and no optimizer.

The modules import one another one way: ``registry -> _builtin -> the optimizers``,
``registry -> plugins``, and all of them ``-> _spec`` (the entry type) ``-> base -> box``.
"""

from __future__ import annotations

import importlib

__all__ = ["available", "make", "register", "spec", "identity", "broken", "minimize", "Box",
           "Optimizer", "replay", "Result", "CallbackInfo", "from_minimize", "from_ioh",
           "PluginError", "guard", "RNGSandbox"]

#: public name -> the submodule that defines it
_EXPORTS = {
    "Box": "box",
    "Optimizer": "base", "Result": "base", "CallbackInfo": "base", "minimize": "base",
    "replay": "base",
    "Spec": "registry", "available": "registry", "make": "registry", "register": "registry",
    "register_prefix": "registry", "spec": "registry", "identity": "registry",
    "broken": "registry",
    "PluginError": "plugins", "guard": "plugins",
    "from_minimize": "adapters", "from_ioh": "adapters",
    "RNGSandbox": "_sandbox",
    "DifferentialEvolution": "baselines", "NelderMead": "baselines", "OnePlusOneES": "baselines",
    "RandomSearch": "baselines", "SobolSearch": "baselines",
    "CMAES": "cmaes", "DirectFOA": "foa", "SmellFOA": "foa", "IGA": "ga",
    "NevergradOptimizer": "peers", "OptunaOptimizer": "peers", "have": "peers",
    "SB3Bandit": "rl",
}
_SUBMODULES = {"adapters", "base", "baselines", "box", "cmaes", "foa", "ga", "peers", "plugins",
               "registry", "rl"}


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'optimizers' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | _SUBMODULES)
