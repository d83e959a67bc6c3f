"""The built-in optimizers' registrations, run on the first use of the registry
(``optimizers.available()``, ``make``, ``spec``, ``register``), not on ``import optimizers``."""

from __future__ import annotations

from .baselines import DifferentialEvolution, NelderMead, OnePlusOneES, RandomSearch, SobolSearch
from .cmaes import CMAES
from .foa import DirectFOA, SmellFOA
from .ga import IGA
from .peers import OPTUNA_SAMPLERS, NevergradOptimizer, OptunaOptimizer, have
from .registry import Spec, register, register_prefix
from .rl import SB3Bandit

# ---- the registered, configured optimizers -------------------------------------------------
# FOA grid {Pan encoding, direct} x {fixed, adaptive step}: each pair changes one thing.
register("foa", SmellFOA, step="fixed",
         description="Pan's FOA (2012), eq. (44)-(47), S = 1/Dist encoding, fixed step R = 1")
register("afoa", SmellFOA, step="adaptive",
         description="AFOA (Ding & Li 2020), eq. (48)-(49) as printed (raw cost), "
                     "S = 1/Dist encoding")
register("foa-direct", DirectFOA, step="fixed",
         description="FOA, direct encoding, constant radius h_unit * R = 0.02")
register("afoa-direct", DirectFOA, step="adaptive",
         description="AFOA step law eq. (48) on the direct encoding, radius h_unit * h")
register("afoa-scaled", SmellFOA, step="adaptive", scale="first",
         description="AFOA, eq. (48) on costs / first iteration's best (scale-free), "
                     "S = 1/Dist encoding")
register("afoa-direct-scaled", DirectFOA, step="adaptive", scale="first",
         description="scale-free eq. (48) on the direct encoding")
register("foa-direct-shrink", DirectFOA, step="shrink",
         description="FOA, direct encoding, radius shrinking geometrically 0.25 -> 1e-3")
register("iga", IGA, description="our reconstructed GA: SBX + polynomial mutation, rank-based "
                                 "adaptive probabilities, no re-evaluation, safe elitism")
register("random", RandomSearch, description="uniform random search")
register("sobol", SobolSearch, description="scrambled Sobol' sequence")
register("cmaes", CMAES, description="pycma CMA-ES in the unit cube, value-free restarts")
register("cmaes-ipop", CMAES, incpopsize=2.0,
         description="IPOP-CMA-ES: population doubled at each restart")
register("de", DifferentialEvolution, description="DE/rand/1/bin, bounce-back")
register("one-plus-one-es", OnePlusOneES, description="(1+1)-ES, 1/5th rule, restarts")
register("nelder-mead", NelderMead, description="Nelder-Mead (adaptive coefficients), restarts")
register("ppo", SB3Bandit, algo="ppo", description="SB3 PPO on a one-step bandit")
register("sac", SB3Bandit, algo="sac", description="SB3 SAC on a one-step bandit")
register("td3", SB3Bandit, algo="td3", description="SB3 TD3 on a one-step bandit")

# ---- peers (optional extra `peers`): listed only when the library is installed --------------
if have("nevergrad"):
    for _n, _d in (("NGOpt", "Nevergrad's algorithm selector (NGOpt)"),
                   ("TwoPointsDE", "Nevergrad TwoPointsDE (DE, two-point crossover)"),
                   ("PSO", "Nevergrad particle swarm")):
        register(f"ng:{_n}", NevergradOptimizer, optimizer=_n, description=_d)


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


register_prefix("ng:", _ng_spec)
register_prefix("optuna:", _optuna_spec)
if have("optuna"):
    register("optuna:tpe", OptunaOptimizer, sampler="tpe",
             description="Optuna multivariate TPE (constant liar within a batch)")
    if have("cmaes"):                      # Optuna's CmaEsSampler needs CyberAgent's cmaes
        register("optuna:cmaes", OptunaOptimizer, sampler="cmaes",
                 description="Optuna CMA-ES sampler")
    if have("torch") and have("scipy"):
        register("optuna:gp", OptunaOptimizer, sampler="gp",
                 description="Optuna Gaussian-process sampler")
