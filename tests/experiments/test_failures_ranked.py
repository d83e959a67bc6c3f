"""A plan in which one optimizer crashes in one run: the crash is a failed row that ranks last
in its (task, run) block and is counted in the optimizer's summary, never dropped."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as ss

from experiments import leaderboard as L
from experiments.leaderboard import report as R

CRASHY = "tests.experiments.lb_helpers:crash_in_run"


@pytest.fixture(scope="module")
def crashed(tmp_path_factory):
    d = tmp_path_factory.mktemp("crash")
    plan = L.build_plan("quick", tasks=["paper-step"], optimizers=["random", "cmaes", CRASHY],
                        runs=3, budget=20)
    seed = next(c.optimizer_seed for c in plan.cells if c.optimizer == CRASHY and c.run == 1)
    mp = pytest.MonkeyPatch()
    mp.setenv("QUADATT_TEST_CRASH_SEED", str(seed))
    try:
        res = L.run(plan, store=str(d / "c.db"))        # serially, in this process
    finally:
        mp.undo()
    files = res.report(str(d / "out"), with_figures=False)
    return res, files, (d / "out" / "leaderboard.md").read_text()


def test_the_crash_is_a_failed_row_with_its_reason(crashed):
    res = crashed[0]
    assert (res.done, res.failed, res.missing) == (8, 1, 0)
    (bad,) = [r for r in res.rows if r.status == "failed"]
    assert (bad.optimizer, bad.run) == (CRASHY, 1)
    assert "RuntimeError: crashed in the run with optimizer seed" in bad.error


def test_the_crash_ranks_last_in_its_block_and_the_block_stays(crashed):
    res = crashed[0]
    (st,) = R.stats_of(res.rows, res.refs)
    assert st.runs == (0, 1, 2) and st.incomplete == ()     # run 1 is not dropped
    j, r = st.names.index(CRASHY), st.runs.index(1)
    assert st.M[r, j] == math.inf
    ranks = ss.rankdata(st.M, axis=1)
    assert ranks[r, j] == 3.0                                # below both finished runs
    np.testing.assert_allclose(st.ranks, ranks.mean(axis=0))
    # the plug-in is random search on random's seeds, so blocks 0 and 2 tie (half each) and
    # the crash in block 1 is random's win: P(random < crashy) = (0.5 + 1 + 0.5) / 3
    i = st.names.index("random")
    assert st.M[0, i] == st.M[0, j] and st.M[2, i] == st.M[2, j]
    assert st.poi[i, j] == pytest.approx(2 / 3)


def test_the_crash_is_counted_in_the_summary(crashed):
    res, files, md = crashed
    row = next(s for s in files["summary"] if s["optimizer"] == CRASHY)
    done = sorted(r.heldout_cost for r in res.rows
                  if r.optimizer == CRASHY and r.status == "done")
    assert (row["runs"], row["failed"], row["fail_share"]) == (2, 1, pytest.approx(1 / 3))
    assert row["median_heldout"] == done[1]          # median of (a, b, +inf): the larger one
    assert row["success_rate"] == pytest.approx(sum(c < res.refs["paper-step"]
                                                    for c in done) / 3)
    assert f"| {CRASHY} | 2 | 1 (33%) |" in md
    # 3 runs cannot reject, and the report says so
    assert "**paper-step: 3 paired runs cannot reject at 0.05**" in md
    assert files["notes"] and files["notes"][0].startswith("paper-step: 3 paired runs")
