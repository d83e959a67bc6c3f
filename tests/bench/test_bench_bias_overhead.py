"""Structural-bias probe and overhead benchmark."""

from __future__ import annotations

import numpy as np

from experiments.bench.bias import main as bias_main
from experiments.bench.bias import structural_bias
from experiments.bench.overhead import overhead_rows


def test_foa_is_biased_towards_a_corner_and_random_is_not():
    foa = structural_bias("foa", dim=12, budget=400, seeds=range(20))
    rnd = structural_bias("random", dim=12, budget=400, seeds=range(20))
    direct = structural_bias("foa-direct", dim=12, budget=400, seeds=range(20))
    assert foa["mean"] < 0.2 and foa["ks"] > 0.4 and foa["ks_pvalue"] < 1e-10, foa
    assert abs(rnd["mean"] - 0.5) < 0.08 and rnd["ks_pvalue"] > 1e-3, rnd
    assert abs(direct["mean"] - 0.5) < 0.08 and direct["ks_pvalue"] > 1e-3, direct
    assert rnd["n_seeds"] == 20 and rnd["dim"] == 12 and rnd["budget"] == 400


def test_bias_probe_is_reproducible_and_cli_prints_a_row(capsys):
    a = structural_bias("de", dim=5, budget=100, seeds=[1, 2])
    b = structural_bias("de", dim=5, budget=100, seeds=[1, 2])
    assert a == b
    bias_main(["--dim", "3", "--budget", "50", "--seeds", "2", "random", "afoa"])
    out = capsys.readouterr().out
    assert "random" in out and "afoa" in out and "budget=50" in out


FAST = ["afoa", "foa", "iga", "random", "sobol", "de"]


def test_overhead_rows_measure_every_named_optimizer():
    # the 100 us target is judged by `quadatt bench` (ratios, same-run baselines), not here:
    # a timed assertion in a test flakes on a shared machine
    rows = overhead_rows(dim=12, budget=2000, names=FAST, repeats=1)
    assert [r["name"] for r in rows] == FAST
    for r in rows:
        assert set(r) >= {"name", "us_per_eval", "batch"}
        assert np.isfinite(r["us_per_eval"]) and r["us_per_eval"] > 0, r
