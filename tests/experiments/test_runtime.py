"""The experiment runtime under both commands (experiments/runtime/): the coordinator's loop
(stages, commits as results arrive, resubmitted jobs, the store claimed throughout), and what
`quadatt paper` gets from it that the leaderboard had: one coordinator per store, per-cell time
limits; and `--report-only` reporting the plan the store holds without timing the machine."""
from __future__ import annotations

import os

import pytest

from experiments.cli import main
from experiments.leaderboard import timemodel
from experiments.runtime import coordinator
from experiments.runtime.executor import Executor
from experiments.runtime.store import Store, StoreBusy
from tests.experiments import fault_helpers as F
from tests.experiments.lb_helpers import table


def square(x):
    """A job function (module level: pickled by reference)."""
    return x * x


class _Held:
    """A stage's commit that checks the claim: a second coordinator is refused meanwhile."""

    def __init__(self, path):
        self.path, self.seen = path, []

    def __call__(self, store, item, result):
        with pytest.raises(StoreBusy):
            with Store(self.path).claim():
                pass
        self.seen.append((item, result))


def test_the_coordinator_commits_each_result_under_the_claim_and_reruns_what_is_resubmitted(
        tmp_path):
    db = str(tmp_path / "c.db")
    commit = _Held(db)

    def on_fault(job, fault):            # never called: nothing faults here
        raise AssertionError(fault)

    stage = coordinator.Stage("squares", square, lambda st: [2, 3], commit, on_fault=on_fault)
    told = []
    with Store(db) as st:
        ran = coordinator.run(st, [stage], Executor(), progress=lambda *a: told.append(a))
    assert commit.seen == [(2, 4), (3, 9)] and ran.stored == {"squares": 2}
    assert told == [(1, 2, 2, 4), (2, 2, 3, 9)]
    assert not os.path.exists(db + ".lock")                       # released at the end

    # a job given up on is replaced by the jobs its on_fault names, after the others
    class Flaky(Executor):
        def map_unordered(self, fn, jobs, key=None, *, time_limit=None, on_fault=None):
            for j in jobs:
                yield j, (on_fault(j, None) if j == 5 else fn(j))

    resub = coordinator.Stage("r", square, lambda st: [5, 6], lambda *a: None,
                              on_fault=lambda j, f: coordinator.Resubmit((7, 8), "5 rerun"))
    ex = Flaky()
    assert list(coordinator.results(resub, [5, 6], ex)) == [(6, 36), (7, 49), (8, 64)]
    assert ex.events == ["5 rerun"]


@pytest.fixture
def tiny_paper(monkeypatch):
    """The quick paper config, one Case 2/3 setting, Case 1 with afoa and the given extra
    optimizers (a monkeypatched case list)."""
    from experiments.paper import cases as C

    monkeypatch.setattr(C, "settings", lambda cfg: [C.Setting("printed", "as printed")])

    def with_optimizers(*names):
        monkeypatch.setattr(C, "case1_optimizers", lambda: (["afoa", *names], []))

    return with_optimizers


def test_paper_refuses_a_second_coordinator_naming_the_first(tmp_path, capsys, tiny_paper):
    tiny_paper()
    out = tmp_path / "p"
    out.mkdir()
    db = str(out / "paper.db")
    with Store(db) as first, first.claim():
        assert main(["paper", "--quick", "--workers", "1", "--out", str(out)]) == 2
        owner = F.lock_owner(db)
    err = capsys.readouterr().err
    assert f"store {db!r} is being written by another coordinator: pid {os.getpid()} on host "\
           f"{owner['host']}" in err and "--report-only" in err
    assert table(db, "SELECT COUNT(*) FROM paper_evals") == [(0,)]     # refused before work
    assert table(db, "SELECT COUNT(*) FROM runs") == [(0,)]


def test_paper_stores_a_hanging_case1_cell_as_timed_out_and_completes(tmp_path, capsys,
                                                                       tiny_paper):
    tiny_paper("fault-hang")                 # hangs in a worker process (not in the probe)
    out = tmp_path / "p"
    with F.plugins():
        assert main(["paper", "--quick", "--workers", "2", "--cell-timeout", "20",
                     "--preload", F.MODULE, "--out", str(out)]) == 0
    db = str(out / "paper.db")
    rows = table(db, "SELECT optimizer, status, error FROM runs ORDER BY optimizer, run")
    assert rows == [("afoa", "done", None)] * 2 + [("fault-hang", "failed",
                                                    "timed out after 20 s")] * 2
    assert table(db, "SELECT COUNT(*) FROM paper_evals")[0][0] > 0   # Cases 2-3 completed
    assert (out / "REPORT.md").exists()
    assert "timed out after 20 s: its worker was killed" in capsys.readouterr().out


def _no_timing(monkeypatch):
    def measured(*a, **k):
        raise AssertionError("--report-only timed the machine")

    monkeypatch.setattr(timemodel, "time_model", measured)


def test_report_only_reports_the_plan_the_store_holds_with_its_recorded_estimate(
        tmp_path, monkeypatch, capsys):
    db, out, again = (str(tmp_path / n) for n in ("lb.db", "out", "again"))
    args = ["leaderboard", "--plan", "quick", "--tasks", "paper-step", "--optimizers", "random",
            "--runs", "1", "--budget", "10", "--workers", "1", "--quiet", "--store", db]
    assert main([*args, "--out", out]) == 0
    capsys.readouterr()
    _no_timing(monkeypatch)
    # no --plan: the store's plan (quick, with the options it was run with), nothing timed
    rest = ["--tasks", "paper-step", "--optimizers", "random", "--runs", "1", "--budget", "10"]
    assert main(["leaderboard", "--report-only", "--store", db, "--out", again, *rest]) == 0
    assert "1 done, 0 failed, 0 missing of 1 cells" in capsys.readouterr().out
    for name in ("leaderboard.md", "runs.csv", "summary.csv"):   # the run's report, estimate too
        with open(os.path.join(out, name)) as a, open(os.path.join(again, name)) as b:
            assert a.read() == b.read(), name
    with open(os.path.join(again, "leaderboard.md")) as fh:
        assert "cells, budget 10; estimated" in fh.read()
    # a plan the store holds none of: reported with a note naming what it does hold
    assert main(["leaderboard", "--report-only", "--plan", "default", "--store", db,
                 "--out", str(tmp_path / "d")]) == 0
    said = capsys.readouterr().out
    assert "0 done, 0 failed, 330 missing" in said


def test_report_only_asks_for_a_plan_when_the_store_holds_several_or_none(tmp_path, monkeypatch,
                                                                         capsys):
    db = str(tmp_path / "lb.db")
    common = ["--tasks", "paper-step", "--optimizers", "random", "--workers", "1", "--quiet",
              "--store", db, "--out", str(tmp_path / "o")]
    assert main(["leaderboard", "--plan", "quick", "--runs", "1", "--budget", "10", *common]) == 0
    assert main(["leaderboard", "--plan", "quick", "--runs", "1", "--budget", "12", *common]) == 0
    capsys.readouterr()
    _no_timing(monkeypatch)
    # the store holds one cell of quick at budget 10: asked for budget 12's options it has it too
    assert main(["leaderboard", "--report-only", "--store", db, "--out", str(tmp_path / "r"),
                 "--tasks", "paper-step", "--optimizers", "random", "--runs", "1",
                 "--budget", "11"]) == 2
    err = capsys.readouterr().err
    assert "holds no cell of any plan built with these options; give --plan" in err
    with Store(db) as st:
        assert {r.budget for r in st.runs()} == {10, 12} and len(st.plan_runs()) == 2
