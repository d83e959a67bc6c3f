"""evaluate-agent in residual mode: a policy on the tuned base gains, scored on the leaderboard's
held-out bank beside those gains (median, IQR, lost share, peak torque, paired Wilcoxon)."""
import numpy as np
import pytest
from scipy import stats

from experiments.leaderboard import agents
from experiments.leaderboard import specs as T
from quad_att_env import tuned
from quad_att_env.env.score import score_policy

ZERO = "experiments.leaderboard.agents:zero_residual"
ROLL = np.array([0.2, 0.0, 0.0], np.float32)


def roll_push(obs):
    """A constant residual: +0.2 x residual_scale x the roll limit, all episode long."""
    return ROLL


def _quick(name):
    return T.get_spec(name).with_horizon(2.0)  # the quick plan's horizon


@pytest.mark.parametrize("task", ["paper-step-limited", "robust"])
def test_zero_residual_scores_exactly_the_base_gains_on_the_heldout_bank(tmp_path, task):
    """A zero residual is the base controller: its held-out cost is the leaderboard objective
    of the tuned gains on the same bank, bit for bit (robust: 4 inertia variants combined)."""
    row = agents.evaluate_agent(str(tmp_path / "s.db"), ZERO, task=task, mode="residual",
                                plan="quick")
    assert row.status == "done", row.error
    spec = _quick(task)
    held = T.heldout_scenarios(spec, 0)
    expected = float(T.Objective(spec, held)(tuned.residual_base_gains())[0])
    assert row.heldout_cost == expected == row.base_heldout_cost
    assert row.heldout_episodes == held.n_episodes == (32 if task != "robust" else 128)
    assert row.wilcoxon_p is None and row.wins == 0
    assert row.lost_share == row.base_lost_share
    assert row.heldout_median == row.base_heldout_median


def test_residual_policy_row_pairs_it_with_its_base_gains(tmp_path):
    """A constant roll push: the row's distribution and paired test equal those computed
    independently, the policy through the vector env's score_policy and the base gains
    through task.evaluate, seed by seed."""
    row = agents.evaluate_agent(str(tmp_path / "s.db"), f"{__name__}:roll_push",
                                task="paper-step-limited", mode="residual", plan="quick")
    assert row.status == "done", row.error
    spec = _quick("paper-step-limited")
    held = T.heldout_scenarios(spec, 0)
    kw = dict(task="paper-step", torque_limit="paper", horizon=2.0, action_mode="residual")
    pol = score_policy(lambda o: np.tile(ROLL, (len(o), 1)), held.gusts, **kw)
    (task,) = T.Objective(spec, held).tasks
    base = np.array([task.evaluate(tuned.residual_base_gains(), seeds=(g,))[0]
                     for g in held.gusts])
    np.testing.assert_allclose(row.heldout_cost, pol.cost.mean(), rtol=1e-12)
    q25, q50, q75 = np.percentile(pol.cost, [25, 50, 75])
    assert (row.heldout_q25, row.heldout_median, row.heldout_q75) == pytest.approx(
        (q25, q50, q75), rel=1e-12)
    assert row.lost_share == pol.lost.mean()
    assert row.peak_torque == pytest.approx(pol.peak_torque.max(axis=0).tolist(), rel=1e-12)
    assert row.base_heldout_cost == pytest.approx(base.mean(), rel=1e-12)
    assert row.base_heldout_median == pytest.approx(np.median(base), rel=1e-12)
    assert row.wins == int(np.sum(pol.cost < base))
    assert row.wilcoxon_p == pytest.approx(stats.wilcoxon(pol.cost, base).pvalue, rel=1e-9)
    # a steady push on roll moves the roll step off its tuned trajectory: a real difference
    assert row.heldout_median != row.base_heldout_median
    assert row.peak_torque[0] <= 1.885 + 1e-9  # the Table-1-derived roll limit [N m]


def test_unknown_mode_names_the_allowed_ones(tmp_path):
    with pytest.raises(ValueError, match=r"'bogus'.*\['gains', 'torque', 'residual'\]|"
                                         r"\['gains', 'torque', 'residual'\].*'bogus'"):
        agents.evaluate_agent(str(tmp_path / "s.db"), ZERO, mode="bogus")
    assert not (tmp_path / "s.db").exists()  # refused before the store is opened


def test_cli_residual_mode_prints_the_paired_test_and_stores_every_column(tmp_path, capsys):
    """``quadatt evaluate-agent --mode residual`` (a constant roll push given as module:callable,
    the quick plan's 2 s horizon, the 32-seed bank): the printed base cost, p and wins are
    the stored row's, and the row reads back with every distribution column (peak torque a
    list of 3)."""
    from experiments.cli import main
    from experiments.runtime.store import Store

    db = str(tmp_path / "s.db")
    assert main(["evaluate-agent", "--agent", f"{__name__}:roll_push", "--mode", "residual",
                 "--task", "paper-step-limited", "--plan", "quick", "--store", db]) == 0
    out = capsys.readouterr().out
    with Store(db, readonly=True) as st:
        (p,) = st.policies()
    assert p.mode == "residual" and p.status == "done" and p.heldout_episodes == 32
    assert f"held-out cost {p.base_heldout_cost:.6g}" in out
    assert f"paired Wilcoxon p = {p.wilcoxon_p:.3g}" in out
    assert f"wins {p.wins}/32 episodes" in out
    assert f"episode median {p.heldout_median:.6g}" in out
    assert isinstance(p.wins, int) and 0 <= p.wins <= 32
    assert len(p.peak_torque) == 3 and all(isinstance(u, float) for u in p.peak_torque)
    assert p.heldout_q25 <= p.heldout_median <= p.heldout_q75
    assert p.base_lost_share is not None and 0.0 < p.wilcoxon_p <= 1.0
    # the gains of the base controller are not the policy: the two costs differ
    assert p.base_heldout_cost != p.heldout_cost


def test_cli_residual_zero_residual_ties_every_episode(tmp_path, capsys):
    from experiments.cli import main

    db = str(tmp_path / "s.db")
    assert main(["evaluate-agent", "--agent", ZERO, "--mode", "residual", "--task",
                 "paper-step-limited", "--plan", "quick", "--store", db]) == 0
    assert "paired Wilcoxon p = n/a (every episode ties); the policy wins 0/32 episodes" in \
        capsys.readouterr().out


def test_cli_refuses_an_unknown_mode_with_exit_2(tmp_path, capsys):
    from experiments.cli import main

    db = str(tmp_path / "s.db")
    assert main(["evaluate-agent", "--agent", ZERO, "--mode", "resid", "--store", db]) == 2
    err = capsys.readouterr().err
    assert "'resid'" in err and "'gains', 'torque', 'residual'" in err
    assert not (tmp_path / "s.db").exists()


def test_a_policy_whose_episodes_diverge_scores_what_the_objective_says():
    """Gains at the box's upper corner diverge numerically on every held-out episode of
    `paper-step` (bounded failure rule: each episode priced at C_max by eq. 50's guard): the
    policy's held-out cost is the leaderboard objective of those gains, not a rank penalty."""
    spec = _quick("paper-step")
    held = T.heldout_scenarios(spec, 0)
    obj = T.Objective(spec, held)
    top = np.ones(obj.space.dim, np.float32)           # gains mode: +1 = each gain's upper bound
    ep = agents.heldout_episodes(lambda o: top, spec, 0, "gains")
    assert ep["diverged"].all()
    expected = float(obj(obj.space.from_unit(np.ones((1, obj.space.dim))))[0])
    assert agents.combined_cost(ep) == pytest.approx(expected, rel=1e-12)
