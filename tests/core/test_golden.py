"""Golden values: the model as printed (every option at its default) must not move.

The numbers in ``GOLDEN`` were computed at commit f85235a (main, before any model option of
issue 28 existed) by :func:`compute` below, on this project's pinned numpy/numba, and are
stored as their ``repr``: the test asserts exact float equality. Any change that moves one of
them changes the default model and must say so (docs/model.md); an option that is off by
default (``motor_tau=None``, ...) must leave every one of them bit for bit.

What they cover: Case 1 (``paper-step``, Table 2 gains) per-channel ITSE, RMSE, ME and max|u|
for gust seeds 0..2 (one episode at a time, ``Task.simulate``); ``Task.evaluate`` of the
paper's gains for seeds 0..3 one by one, and over the bank 0..7 (8 episodes: the kernel's
lanes); a seeded batch of 8 gain vectors from the box (lanes, with failures); the paper's
torque limit; LADRC and SMC-LESO on Cases 1 and 3; Case 3 with NFTSMC; and the return of
``QuadAttitude-v0`` over one episode of a constant action (the single env's path).
"""
from __future__ import annotations

import numpy as np
import pytest

from quad_att_env import make_task
from quad_att_env.env import QuadAttitudeEnv

GOLDEN = {
    'case1/seed0/roll/itse': 0.004223265752226871,
    'case1/seed0/roll/rmse': 0.08490135532479967,
    'case1/seed0/roll/me': 1.0,
    'case1/seed0/roll/max_abs_u': 75.59488651821678,
    'case1/seed0/pitch/itse': 0.0016564289344178215,
    'case1/seed0/pitch/rmse': 0.06949398114319744,
    'case1/seed0/pitch/me': 1.0,
    'case1/seed0/pitch/max_abs_u': 60.7330003045174,
    'case1/seed0/yaw/itse': 0.0010327936152433252,
    'case1/seed0/yaw/rmse': 0.04238870574913653,
    'case1/seed0/yaw/me': 0.5,
    'case1/seed0/yaw/max_abs_u': 16.91878117083141,
    'case1/seed1/roll/itse': 0.004222103508006977,
    'case1/seed1/roll/rmse': 0.08490177143721513,
    'case1/seed1/roll/me': 1.0,
    'case1/seed1/roll/max_abs_u': 75.59488651821678,
    'case1/seed1/pitch/itse': 0.0016560596274356135,
    'case1/seed1/pitch/rmse': 0.06949341726602323,
    'case1/seed1/pitch/me': 1.0,
    'case1/seed1/pitch/max_abs_u': 60.7330003045174,
    'case1/seed1/yaw/itse': 0.0010334831292101614,
    'case1/seed1/yaw/rmse': 0.04239005847624984,
    'case1/seed1/yaw/me': 0.5,
    'case1/seed1/yaw/max_abs_u': 16.91878117083141,
    'case1/seed2/roll/itse': 0.004224091561992631,
    'case1/seed2/roll/rmse': 0.08490151637747215,
    'case1/seed2/roll/me': 1.0,
    'case1/seed2/roll/max_abs_u': 75.59488651821678,
    'case1/seed2/pitch/itse': 0.0016560454753429394,
    'case1/seed2/pitch/rmse': 0.06949282056584609,
    'case1/seed2/pitch/me': 1.0,
    'case1/seed2/pitch/max_abs_u': 60.7330003045174,
    'case1/seed2/yaw/itse': 0.0010346180801016533,
    'case1/seed2/yaw/rmse': 0.04239508039372543,
    'case1/seed2/yaw/me': 0.5,
    'case1/seed2/yaw/max_abs_u': 16.91878117083141,
    'paper-step/evaluate/seed0': 0.006912488301888018,
    'paper-step/evaluate/seed1': 0.006911646264652752,
    'paper-step/evaluate/seed2': 0.006914755117437225,
    'paper-step/evaluate/seed3': 0.006911082622972954,
    'paper-step/evaluate/bank0-7': 0.006913379471970876,
    'paper-step/evaluate/random0': 0.049880063534751065,
    'paper-step/evaluate/random1': 0.040595529121886194,
    'paper-step/evaluate/random2': 0.22243296368562204,
    'paper-step/evaluate/random3': 0.0882784154229461,
    'paper-step/evaluate/random4': 0.213543307040874,
    'paper-step/evaluate/random5': 0.24478317753260967,
    'paper-step/evaluate/random6': 0.18383021066966165,
    'paper-step/evaluate/random7': 0.042566281486700455,
    'paper-step/torque-limit-paper/evaluate': 4.834946117425199,
    'paper-step/torque-limit-paper/seed0/roll/itse': 0.01816952299537444,
    'paper-step/ladrc/evaluate': 4.4677910651164176e-05,
    'paper-cosine/ladrc/seed1/roll/itse': 0.00023773913269240543,
    'paper-cosine/ladrc/seed1/roll/rmse': 0.0021722301461363975,
    'paper-step/smc-leso/evaluate': 0.17082661923551606,
    'paper-cosine/smc-leso/seed1/roll/itse': 0.01737800015882166,
    'paper-cosine/smc-leso/seed1/roll/rmse': 0.018069325693273745,
    'paper-cosine/nftsmc-leso/evaluate': 0.0022811750567941617,
    'env/paper-step/paper-gains/gust7/return': -0.006910444526376939,
}


def _env_return(seed: int, gust_seed: int) -> float:
    env = QuadAttitudeEnv("paper-step")
    a = env.task.space.to_symmetric(env.task.paper_gains()).astype(np.float32)
    env.reset(seed=seed, options={"gust_seed": gust_seed})
    ret = 0.0
    while True:
        _, r, term, trunc, _ = env.step(a)
        ret += r
        if term or trunc:
            return ret


def compute() -> dict[str, float]:
    """Every golden number, recomputed from the current code."""
    out = {}
    t = make_task("paper-step")
    g = t.paper_gains()
    for seed in (0, 1, 2):
        r = t.simulate(g, seed=seed)
        for ch in ("roll", "pitch", "yaw"):
            for m in ("itse", "rmse", "me", "max_abs_u"):
                out[f"case1/seed{seed}/{ch}/{m}"] = r.metrics[ch][m]
    for seed in range(4):
        out[f"paper-step/evaluate/seed{seed}"] = float(t.evaluate(g, seeds=(seed,))[0])
    out["paper-step/evaluate/bank0-7"] = float(t.evaluate(g, seeds=range(8))[0])
    u = np.random.default_rng(28).uniform(-1.0, 1.0, size=(8, t.space.dim))
    for i, c in enumerate(t.evaluate(t.space.from_symmetric(u))):
        out[f"paper-step/evaluate/random{i}"] = float(c)
    tl = make_task("paper-step", torque_limit="paper")
    out["paper-step/torque-limit-paper/evaluate"] = float(tl.evaluate(g)[0])
    out["paper-step/torque-limit-paper/seed0/roll/itse"] = tl.simulate(g).metrics["roll"]["itse"]
    for ctrl in ("ladrc", "smc-leso"):
        tc = make_task("paper-step", controller=ctrl)
        out[f"paper-step/{ctrl}/evaluate"] = float(tc.evaluate(tc.paper_gains())[0])
        tc = make_task("paper-cosine", controller=ctrl)
        r = tc.simulate(tc.paper_gains(), seed=1)
        out[f"paper-cosine/{ctrl}/seed1/roll/itse"] = r.metrics["roll"]["itse"]
        out[f"paper-cosine/{ctrl}/seed1/roll/rmse"] = r.metrics["roll"]["rmse"]
    tc = make_task("paper-cosine")
    out["paper-cosine/nftsmc-leso/evaluate"] = float(tc.evaluate(tc.paper_gains())[0])
    out["env/paper-step/paper-gains/gust7/return"] = _env_return(4, 7)
    return out


@pytest.fixture(scope="module")
def computed() -> dict[str, float]:
    return compute()


def test_golden_names_match(computed):
    assert sorted(computed) == sorted(GOLDEN)


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_value(computed, name):
    assert computed[name] == GOLDEN[name], (name, computed[name], GOLDEN[name])


if __name__ == "__main__":  # print the table (only to re-pin after a deliberate model change)
    for k, v in compute().items():
        print(f"    {k!r}: {v!r},")
