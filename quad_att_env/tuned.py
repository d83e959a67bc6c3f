"""Tuned gain sets used as defaults: measured constants, kept in this one dated place.

``RESIDUAL_BASE["nftsmc-leso"]``: the base controller of the env's ``action_mode="residual"``,
the best gains CMA-ES found on torque-limited Case 1 (the leaderboard's
``paper-step-limited``), averaged over a training gust bank disjoint from the RL demo's
held-out seeds (1000..1019). Produced by (also ``python -m experiments.rl_demo --tune-base``)::

    from experiments.tune import tune
    tune("paper-step", "cmaes", budget=2000, seed=0, gust_seeds=range(16),
         torque_limit="paper")   # i.e. optimizers.make("cmaes", dim=12, budget=2000, seed=0)

on 2026-12-17, quad-att-env 0.2.0 at commit f2bf333 (kernel with MODE_RESIDUAL), 770 s wall
on 2 shared cores (load average ~6). Best cost 0.054249 (mean ITSE over gust seeds 0..15,
bounded failure rule; Table 2's gains on the same bank: 48.33, some seeds lost). The values
below are that run's best point, to full precision; ``tests/env/test_env_residual.py`` checks
the cost is still what it was (a golden value of this code, not an independent one).
"""
from __future__ import annotations

import numpy as np

from .params import check_controller

#: training gust bank and cost of the run that produced RESIDUAL_BASE
RESIDUAL_BASE_BANK = tuple(range(16))
RESIDUAL_BASE_COST = 0.05424852967602545

# (w_o [rad/s], beta [s^gamma], k1 [1/s], k2 [rad^(1-p)/s]) per channel phi, theta, psi
RESIDUAL_BASE: dict[str, tuple[float, ...]] = {
    "nftsmc-leso": (263.5740366230502, 0.041835944499980564, 4.978198507190527,
                    1619.6326973497053,
                    1217.7208053397078, 0.03691537986272328, 5.442065421981061,
                    734.3996245915222,
                    1191.8184652608304, 0.9573864883063921, 1476.334906224833,
                    273.9289519960981),
}


def residual_base_gains(controller: str = "nftsmc-leso") -> np.ndarray:
    """The residual mode's default base gains of ``controller`` (a fresh array)."""
    if check_controller(controller) not in RESIDUAL_BASE:
        raise ValueError(f"no tuned base gains for controller {controller!r} (tuned: "
                         f"{sorted(RESIDUAL_BASE)}); pass base_gains=")
    return np.array(RESIDUAL_BASE[controller], dtype=float)


#: One tuned set per task of the headroom table (``quadatt headroom``, experiments/headroom.py:
#: CMA-ES, ``optimizers.make("cmaes", dim=12, budget=2000, seed=0)``, mean cost over gust seeds
#: 0..15 of ``make_task(base, **overrides)`` with the table's overrides), run on 2026-12-23 at
#: commit 78094a8 + the headroom command (docs/headroom/tuned.json holds the same values and
#: their training costs). ``paper-step-limited``'s run reproduced RESIDUAL_BASE bit for bit.
#: The RL report's base controller (experiments/rl_report.py); tests/experiments/
#: test_headroom.py checks the training costs are still what they were (golden values of this
#: code).
TASK_TUNED: dict[str, tuple[float, ...]] = {
    "paper-step-limited": RESIDUAL_BASE["nftsmc-leso"],
    "robust": (13.626928028450898, 0.14467983082081515, 1942.1415238955603, 445.4341497921798,
               439.8493424583593, 0.016634069989033863, 19.286423386207073, 277.6375787802521,
               1306.4832949746183, 0.9997776451077649, 727.8452202100209, 11.601861286482363),
    "realistic": (48.57436616553361, 0.028438128626277752, 173.2868737073834,
                  4.8142199391407186, 21.625654257727156, 0.006008373196679086,
                  2.4560975895378916, 717.1014822546475, 36.502068927835225,
                  0.22921215049022256, 52.26516530945297, 674.6864968139589),
}
TASK_TUNED_COST = {"paper-step-limited": 0.054248529676028445, "robust": 0.06724624096696087,
                   "realistic": 0.05174240392522715}


def task_tuned_gains(task: str) -> np.ndarray:
    """The tuned NFTSMC-LESO set of a headroom task (a fresh array)."""
    if task not in TASK_TUNED:
        raise ValueError(f"no tuned set for task {task!r}; tuned: {sorted(TASK_TUNED)}")
    return np.array(TASK_TUNED[task], dtype=float)
