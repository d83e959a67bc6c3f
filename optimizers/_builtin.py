"""The built-in optimizers, as data: :data:`BUILTINS` (the registered, configured variants,
in the order ``available()`` lists them) and :data:`PREFIXES` (``prefix -> resolver``).

:mod:`optimizers.registry` reads both when it is imported (the first ``optimizers.make``,
``available``, ``spec`` or ``register``, not ``import optimizers``); this module imports the
optimizers and :class:`~optimizers._spec.Spec`, never the registry.
"""

from __future__ import annotations

from ._spec import Spec
from .baselines import DifferentialEvolution, NelderMead, OnePlusOneES, RandomSearch, SobolSearch
from .cmaes import CMAES
from .foa import DirectFOA, SmellFOA
from .ga import IGA
from .peers import OPTUNA_SAMPLERS, NevergradOptimizer, OptunaOptimizer, have
from .rl import SB3Bandit

__all__ = ["BUILTINS", "PREFIXES"]

#: the built-in variants, in registration order (filled below; the registry checks the names)
BUILTINS: list[Spec] = []


def _add(name: str, factory, *, description: str = "", **defaults) -> None:
    """Append ``name`` to :data:`BUILTINS` (the signature of :func:`optimizers.register`)."""
    BUILTINS.append(Spec(name, factory, dict(defaults), description))


# ---- the registered, configured optimizers -------------------------------------------------
# FOA grid {Pan encoding, direct} x {fixed, adaptive step}: each pair changes one thing.
_add("foa", SmellFOA, step="fixed",
     description="Pan's FOA (2012), eq. (44)-(47), S = 1/Dist encoding, fixed step R = 1")
_add("afoa", SmellFOA, step="adaptive",
     description="AFOA (Ding & Li 2020), eq. (48)-(49) as printed (raw cost), "
                 "S = 1/Dist encoding")
_add("foa-direct", DirectFOA, step="fixed",
     description="FOA, direct encoding, constant radius h_unit * R = 0.02")
_add("afoa-direct", DirectFOA, step="adaptive",
     description="AFOA step law eq. (48) on the direct encoding, radius h_unit * h")
_add("afoa-scaled", SmellFOA, step="adaptive", scale="first",
     description="AFOA, eq. (48) on costs / first iteration's best (scale-free), "
                 "S = 1/Dist encoding")
_add("afoa-direct-scaled", DirectFOA, step="adaptive", scale="first",
     description="scale-free eq. (48) on the direct encoding")
_add("foa-direct-shrink", DirectFOA, step="shrink",
     description="FOA, direct encoding, radius shrinking geometrically 0.25 -> 1e-3")
_add("iga", IGA, description="our reconstructed GA: SBX + polynomial mutation, rank-based "
                             "adaptive probabilities, no re-evaluation, safe elitism")
_add("random", RandomSearch, description="uniform random search")
_add("sobol", SobolSearch, description="scrambled Sobol' sequence")
_add("cmaes", CMAES, description="pycma CMA-ES in the unit cube, value-free restarts")
_add("cmaes-ipop", CMAES, incpopsize=2.0,
     description="IPOP-CMA-ES: population doubled at each restart")
_add("de", DifferentialEvolution, description="DE/rand/1/bin, bounce-back")
_add("one-plus-one-es", OnePlusOneES, description="(1+1)-ES, 1/5th rule, restarts")
_add("nelder-mead", NelderMead, description="Nelder-Mead (adaptive coefficients), restarts")
_add("ppo", SB3Bandit, algo="ppo", description="SB3 PPO on a one-step bandit")
_add("sac", SB3Bandit, algo="sac", description="SB3 SAC on a one-step bandit")
_add("td3", SB3Bandit, algo="td3", description="SB3 TD3 on a one-step bandit")

# ---- peers (optional extra `peers`): listed only when the library is installed --------------
if have("nevergrad"):
    for _n, _d in (("NGOpt", "Nevergrad's algorithm selector (NGOpt)"),
                   ("TwoPointsDE", "Nevergrad TwoPointsDE (DE, two-point crossover)"),
                   ("PSO", "Nevergrad particle swarm")):
        _add(f"ng:{_n}", NevergradOptimizer, optimizer=_n, description=_d)


def _ng_spec(rest: str) -> Spec:
    """``ng:<Name>`` for any name in Nevergrad's registry (checked when built)."""
    return Spec(f"ng:{rest}", NevergradOptimizer, {"optimizer": rest}, f"Nevergrad {rest}")


def _optuna_spec(rest: str) -> Spec:
    """``optuna:<sampler>`` not registered because its library is missing (``cmaes``, ``torch``,
    or Optuna itself): building it raises the ImportError naming the extra."""
    if rest not in OPTUNA_SAMPLERS:
        raise ValueError(f"unknown Optuna sampler {rest!r} in 'optuna:{rest}'; allowed: "
                         f"{[f'optuna:{s}' for s in OPTUNA_SAMPLERS]}")
    return Spec(f"optuna:{rest}", OptunaOptimizer, {"sampler": rest}, f"Optuna {rest} sampler")


#: ``prefix -> resolver(rest) -> Spec`` for names that are built on demand
PREFIXES = {"ng:": _ng_spec, "optuna:": _optuna_spec}
if have("optuna"):
    _add("optuna:tpe", OptunaOptimizer, sampler="tpe",
         description="Optuna multivariate TPE (constant liar within a batch)")
    if have("cmaes"):                      # Optuna's CmaEsSampler needs CyberAgent's cmaes
        _add("optuna:cmaes", OptunaOptimizer, sampler="cmaes",
             description="Optuna CMA-ES sampler")
    if have("torch") and have("scipy"):
        _add("optuna:gp", OptunaOptimizer, sampler="gp",
             description="Optuna Gaussian-process sampler")
