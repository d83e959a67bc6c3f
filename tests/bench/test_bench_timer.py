"""The one timer of ``quadatt bench`` (experiments/bench/timer.py): rows from cases.

Subjects and baselines here are self-timed (they return the seconds to count), so every
number is exact: the rows' values, baselines, ratios and verdicts are checked to the digit,
and the order of the calls shows the interleaving.
"""
from __future__ import annotations

import math

import pytest

from experiments.bench.timer import Case, Derived, Interleaved, Skip, Static, Timed, measure


def _fixed(seconds, log=None, tag=None, per=1.0):
    def fn():
        if log is not None:
            log.append(tag)
        return seconds
    return Timed(fn, per=per, self_timed=True)


def _quiet(*a):
    pass


def test_speedup_cost_and_rate_rows():
    cases = [
        Case("a", "a: 4 items in 2 ms vs 1 in 10 ms", "ms/episode",
             lambda: (_fixed(0.002, per=4), _fixed(0.010)), target=15.0),
        Case("b", "b: cost", "us/eval", lambda: (_fixed(3e-6), _fixed(1e-4)), kind="cost",
             target=0.01),
        Case("c", "c: rate", "steps/s", lambda: (_fixed(0.5, per=1000), _fixed(0.25, per=1000)),
             target=0.6),
    ]
    a, b, c = measure(cases, repeats=3, say=_quiet)
    assert (a["value"], a["baseline"], a["ratio"], a["ok"]) == pytest.approx((0.5, 10.0, 20.0, 1))
    assert a["target"] == 15.0 and a["ok"] is True
    assert (b["value"], b["baseline"], b["ratio"]) == pytest.approx((3.0, 100.0, 0.03))
    assert b["ok"] is False  # a cost ratio must stay at most its target
    assert (c["value"], c["baseline"], c["ratio"]) == pytest.approx((2000.0, 4000.0, 0.5))
    assert c["ok"] is False
    for r in (a, b, c):
        assert set(r) == {"name", "value", "unit", "baseline", "ratio", "target", "ok"}


def test_interleaving_order_and_warm_up():
    log = []
    cases = [Case("x", "x", "s", lambda: (_fixed(1.0, log, "S"), _fixed(2.0, log, "B")), inner=2),
             Case("y", "y", "s", lambda: (_fixed(1.0, log, "T"), None))]
    rows = measure(cases, repeats=2, say=_quiet)
    assert log == ["S", "B", "T"] + ["S", "B", "S", "B", "T"] * 2
    assert rows[1]["baseline"] is None and rows[1]["ratio"] is None


def test_interleaved_rows_time_both_sides_in_one_call():
    """An Interleaved case's fn runs both sides (once per repetition, after the warm-up) and
    returns both times; the row pairs them as two Timed would be paired."""
    log, times = [], iter([(9.0, 9.0), (3.0, 2.0), (1.5, 1.0), (4.0, 2.0)])

    def both():
        log.append("both")
        return next(times)

    cases = [Case("v", "v: cost", "s/env step",
                  lambda: Interleaved(both, per=10, before=lambda: log.append("fresh")),
                  kind="cost", target=1.3),
             Case("y", "y", "s", lambda: (_fixed(1.0, log, "T"), None))]
    v, _ = measure(cases, repeats=3, say=_quiet)
    assert log == ["fresh", "both", "T"] + ["fresh", "both", "T"] * 3
    assert (v["value"], v["baseline"]) == pytest.approx((0.3, 0.2))  # medians of each side
    assert v["ratio"] == pytest.approx(1.5) and v["ok"] is False  # median of 1.5, 1.5, 2.0


def test_static_skip_derived_and_quick():
    def missing():
        raise Skip("gcc not found")

    cases = [
        Case("s", "check", "abs", lambda: Static(0.0), kind="static", limit=0.0),
        Case("m", "memory", "MB", lambda: Static(9.0, 700.0), kind="static", limit=5.0),
        Case("k", "C loop", "ms/episode", missing),
        Case("t", "timed", "ms/episode", lambda: (_fixed(0.004), _fixed(0.002))),
        Derived("d", "derived", "-", lambda m: 2 * m["t"].ratio(), needs=("t",)),
        Derived("e", "derived of a skipped row", "-", lambda m: 1.0, needs=("k",)),
        Case("slow", "slow", "s", lambda: (_fixed(1.0), None), quick=False),
    ]
    rows = measure(cases, repeats=1, say=_quiet)
    s, m, k, t, d, e, slow = rows
    assert s["ok"] is True and s["target"] == 0.0
    assert m["ok"] is False and m["ratio"] == pytest.approx(700 / 9)
    assert "SKIPPED (gcc not found)" in k["name"] and math.isnan(k["value"])
    assert t["ratio"] == pytest.approx(0.5) and d["value"] == pytest.approx(1.0)
    assert "SKIPPED" in e["name"] and math.isnan(e["value"])
    assert slow["value"] == pytest.approx(1.0)
    quick = measure(cases, repeats=1, quick=True, say=_quiet)
    assert [r["name"] for r in quick] == [r["name"] for r in rows[:-1]]


def test_cores_and_bad_kind():
    rows = measure([Case("t", "t", "s", lambda: (_fixed(0.1), None)),
                    Derived("c", "cores", "cores", lambda m: m["t"].cores(), needs=("t",))],
                   repeats=2, say=_quiet)
    assert rows[1]["value"] == 1.0  # self-timed: the counted seconds are both clocks
    with pytest.raises(ValueError, match="unknown case kind 'fast'"):
        Case("z", "z", "s", lambda: None, kind="fast")
