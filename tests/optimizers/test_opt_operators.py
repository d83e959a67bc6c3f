"""Operators by hand: SBX, polynomial mutation, the FOA encoding (45), the move rule (47), the
AFOA step law (48) under both BestSmell readings, and the IGA's adaptation and survival."""

from __future__ import annotations

import numpy as np
import pytest

import optimizers
from optimizers.foa import FOAParams, afoa_step
from optimizers.ga import adaptive_probability, polynomial_mutation, rank_probability, sbx
from tests.optimizers.opt_helpers import DIM, shifted_sphere

E3 = np.exp(-0.2 * (3 / 100) ** 10)          # exp(-tau (T/T_max)^mu) at T = 3


# ---- SBX and polynomial mutation -----------------------------------------------------------
def _sbx_spread(eta, n=20000):
    rng = np.random.default_rng(0)
    y1, y2 = rng.random((n, 3)), rng.random((n, 3))
    c1, c2 = sbx(rng, y1, y2, eta, p_var=1.0)
    assert np.all((c1 >= 0) & (c1 <= 1) & (c2 >= 0) & (c2 <= 1))
    # SBX children are symmetric about the parents' mean in the unbounded case
    lo, hi = np.minimum(y1, y2), np.maximum(y1, y2)
    near = np.minimum(np.minimum(np.abs(c1 - lo), np.abs(c1 - hi)),
                      np.minimum(np.abs(c2 - lo), np.abs(c2 - hi)))
    return near.mean()


def test_sbx_respects_bounds_and_larger_eta_keeps_children_closer():
    wide, mid, tight = _sbx_spread(1.0), _sbx_spread(15.0), _sbx_spread(100.0)
    assert wide > 1.5 * mid > 1.5 * 1.5 * tight, (wide, mid, tight)


def test_sbx_identical_parents_give_the_parents():
    rng = np.random.default_rng(1)
    y = rng.random((50, 4))
    c1, c2 = sbx(rng, y, y.copy(), 15.0, p_var=1.0)
    assert np.array_equal(c1, y) and np.array_equal(c2, y)


def _pm_step(eta, y, n=20000):
    rng = np.random.default_rng(2)
    Y = np.full((n, 1), y)
    Z = polynomial_mutation(rng, Y, np.ones(n), eta)
    assert np.all((Z >= 0) & (Z <= 1))
    return np.abs(Z - Y).mean()


@pytest.mark.parametrize("y", [0.0, 0.3, 1.0])
def test_polynomial_mutation_bounds_and_eta_effect(y):
    assert _pm_step(2.0, y) > 2 * _pm_step(20.0, y) > 2 * 2 * _pm_step(200.0, y)


def test_polynomial_mutation_rate_zero_changes_nothing():
    rng = np.random.default_rng(3)
    y = rng.random((10, 5))
    assert np.array_equal(polynomial_mutation(rng, y, np.zeros(10), 20.0), y)


# ---- FOA encoding (45) and move rule (47) --------------------------------------------------
def test_pan_encoding_eq45_by_hand():
    opt = optimizers.make("foa", dim=3, budget=20, seed=0)     # loc_lo = 1, loc_hi = 10
    X = np.array([[3.0, 100.0, 0.1]])
    Y = np.array([[4.0, 100.0, 0.1]])
    u = opt.to_unit(X, Y)
    s_lo, s_hi = 1 / (10 * np.sqrt(2)), 1 / np.sqrt(2)
    # Dist = 5, S = 1/5; far away clips to 0; close to the origin clips to 1
    assert u[0, 0] == pytest.approx((0.2 - s_lo) / (s_hi - s_lo), rel=1e-14)
    assert u[0, 0] == pytest.approx((0.2 * np.sqrt(2) - 0.1) / 0.9, rel=1e-12)
    assert u[0, 1] == 0.0 and u[0, 2] == 1.0


@pytest.mark.parametrize("name", ["foa", "foa-direct"])
def test_swarm_moves_only_on_improvement_eq47(name):
    opt = optimizers.make(name, dim=2, budget=100, seed=0, pop_size=4)
    loc = (lambda: opt.u_axis.copy()) if name == "foa-direct" else \
        (lambda: np.concatenate([opt.X_axis, opt.Y_axis]))
    U = opt.ask()
    opt.tell(U, np.array([3.0, 1.0, 2.0, 4.0]))                 # best fly: index 1
    moved = loc()
    assert opt.swarm_cost == 1.0
    expect = opt._U[1] if name == "foa-direct" else np.concatenate([opt._X[1], opt._Y[1]])
    assert np.array_equal(moved, expect)
    U = opt.ask()
    opt.tell(U, np.array([5.0, 1.5, 2.0, 1.0]))                 # tie with the kept best: stay
    assert np.array_equal(loc(), moved) and opt.swarm_cost == 1.0 and opt.iter_cost == 1.0
    U = opt.ask()
    opt.tell(U, np.array([5.0, 0.5, 2.0, 1.0]))                 # better: move to index 1
    assert opt.swarm_cost == 0.5 and not np.array_equal(loc(), moved)


def test_direct_fixed_and_adaptive_differ_only_by_eq48():
    fixed = optimizers.make("foa-direct", dim=DIM, budget=40, seed=3)
    adapt = optimizers.make("afoa-direct", dim=DIM, budget=40, seed=3)
    assert np.array_equal(fixed.u_axis, adapt.u_axis)
    fixed.ask()
    assert fixed.h == 0.02                                      # h_unit * R
    assert adapt.ask() is not None and adapt.h == pytest.approx(0.02 * (0.8 * 1.0 + 1.0))


# ---- AFOA step law (48) ----------------------------------------------------------------------
@pytest.mark.parametrize("best_smell", ["kept", "iteration"])
def test_eq48_step_under_both_bestsmell_readings(best_smell):
    opt = optimizers.make("afoa", dim=2, budget=100, seed=0, pop_size=3, best_smell=best_smell)
    opt.tell(opt.ask(), np.array([0.7, 0.5, 0.9]))              # iteration 1: best 0.5
    opt.tell(opt.ask(), np.array([0.9, 1.2, 2.0]))              # iteration 2: best 0.9, kept 0.5
    opt.ask()                                                   # iteration 3 uses BestSmell_2
    c = 0.5 if best_smell == "kept" else 0.9
    assert opt.h == pytest.approx(0.8 * c * E3 + 1.0, rel=1e-14)   # smell = 1/cost
    opt2 = optimizers.make("afoa", dim=2, budget=100, seed=0, pop_size=3,
                           best_smell=best_smell, smell="cost")
    opt2.tell(opt2.ask(), np.array([0.7, 0.5, 0.9]))
    opt2.tell(opt2.ask(), np.array([0.9, 1.2, 2.0]))
    opt2.ask()
    assert opt2.h == pytest.approx(0.8 / c * E3 + 1.0, rel=1e-14)  # BestSmell = cost, printed


def test_eq48_scale_free_reading_by_hand():
    p = FOAParams(step="adaptive", scale="first")
    assert afoa_step(p, 0.25, 3, 0.5) == pytest.approx(0.8 * 0.5 * E3 + 1.0, rel=1e-9)
    assert afoa_step(p, 250.0, 3, 500.0) == afoa_step(p, 0.25, 3, 0.5)
    assert afoa_step(p, 0.0, 3, 0.0) == 1.0 and afoa_step(p, 1.0, 3, 0.0) == pytest.approx(
        0.8 * E3 + 1.0)
    opt = optimizers.make("afoa-scaled", dim=2, budget=100, seed=0, pop_size=3)
    opt.tell(opt.ask(), np.array([7e8, 5e8, 9e8]))              # ref = 5e8 (diverged gains)
    opt.tell(opt.ask(), np.array([2.5e8, 6e8, 9e8]))
    opt.ask()
    assert opt.ref_cost == 5e8
    assert opt.h == pytest.approx(0.8 * 0.5 * E3 + 1.0, rel=1e-9)   # not capped at h_max


def test_raw_afoa_step_caps_on_large_costs():
    # the finding: with costs >= ~1e3 the as-printed step sits at h_max
    assert afoa_step(FOAParams(step="adaptive"), 5e8, 3) == 1e3


# ---- afoa as printed is unchanged (regression values) --------------------------------------
@pytest.mark.parametrize("scale, smell, total, best", [
    (1.0, "inverse", 1108.7390126200817, 0.9725065402331423),
    (30.0, "inverse", 50.74723645162926, 72.20468937728077),
    (1.0, "cost", 1069.441427492478, 1.1858231431211934),
])
def test_afoa_as_printed_regression_values(scale, smell, total, best):
    # REGRESSION values recorded from the implementation before the scale-free and
    # per-iteration readings were added (not a correctness reference): same seed, same asks
    opt = optimizers.make("afoa", dim=12, budget=400, seed=0, smell=smell)
    A = []
    while not opt.stop():
        U = opt.ask()
        A.append(np.array(U))
        opt.tell(U, scale * shifted_sphere(U))
    assert float(np.concatenate(A).sum()) == pytest.approx(total, rel=1e-12)
    assert opt.recommend()[1] == pytest.approx(best, rel=1e-12)


# ---- IGA ---------------------------------------------------------------------------------------
def test_rank_probability_by_hand_and_robust_to_a_penalised_member():
    assert rank_probability([0.0, 0.25, 0.5, 1.0], 0.6, 0.9) == pytest.approx(
        [0.6, 0.75, 0.9, 0.9])
    c = np.concatenate([np.arange(1.0, 40.0), [1e9]])
    p_mean = adaptive_probability(c, c.min(), c.mean(), 0.6, 0.9)
    assert np.ptp(p_mean[:-1]) < 1e-6                 # the value-based form: no adaptivity left
    iga = optimizers.make("iga", dim=2, budget=200, seed=0)
    iga.pop, iga.pop_cost = np.zeros((40, 2)), c
    p_rank = iga._probabilities(np.arange(40), 0.6, 0.9)
    assert p_rank[0] == 0.6 and p_rank[-1] == 0.9 and np.ptp(p_rank[:20]) > 0.25


def test_iga_never_reevaluates_a_point():
    def plateau(X):
        return np.round(3.0 * np.sum(X, axis=1))
    opt = optimizers.make("iga", dim=3, budget=1500, seed=0)
    A = []
    while not opt.stop():
        U = opt.ask()
        A.append(np.array(U))
        opt.tell(U, plateau(U))
    A = np.concatenate(A)
    assert len(np.unique(A, axis=0)) == len(A) == 1500
    assert opt.n_remutated > 0                          # duplicates did arise and were fixed


def test_iga_elitism_keeps_better_children():
    opt = optimizers.make("iga", dim=2, budget=1000, seed=0, pop_size=4, n_elite=2)
    opt.tell(opt.ask(), np.array([5.0, 6.0, 7.0, 8.0]))
    kids = opt.ask()
    opt.tell(kids, np.array([1.0, 2.0, 3.0, 4.0]))      # all children beat the elites
    assert np.array_equal(opt.pop, kids) and list(opt.pop_cost) == [1, 2, 3, 4]
    old = opt.pop.copy()
    kids = opt.ask()
    opt.tell(kids, np.array([9.0, 1.5, 9.5, 0.5]))      # the two worst children lose to elites
    assert sorted(opt.pop_cost) == [0.5, 1.0, 1.5, 2.0]
    assert any(np.array_equal(r, old[0]) for r in opt.pop)
