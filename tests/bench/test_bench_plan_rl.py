"""The ``plan`` and ``rl`` rows of ``quadatt bench`` and the output timer behind the plan rows.

No timed assertion: the watcher is checked on a command whose output order and minimal gaps
are known (``time.sleep`` waits at least its argument), the plan rows on runs with fixed
figures, the rl rows on their structure after one short measurement.
"""
from __future__ import annotations

import math
import statistics
import subprocess
import sys

import pytest

from experiments.bench.plan import (
    COLD_LIMIT_S,
    FIRST_OUTPUT_LIMIT_S,
    SILENCE_LIMIT_S,
    plan_cases,
    quick_plan_run,
)
from experiments.bench.timer import measure
from experiments.bench.watch import Watched, watch


def _quiet(*a):
    pass


def test_watch_times_lines_carriage_returns_and_the_longest_gap():
    code = ("import sys, time; print('a', flush=True); time.sleep(0.4); "
            "sys.stderr.write('b\\rc\\n'); sys.stderr.flush(); time.sleep(0.1); print('d'); "
            "sys.exit(3)")
    w = watch([sys.executable, "-c", code])
    assert w.returncode == 3
    assert [s for _, s in w.lines] == ["a", "b", "c", "d"]  # stderr too; \r ends a line
    times = [t for t, _ in w.lines]
    assert times == sorted(times) and w.first_s == times[0]
    assert times[1] - times[0] >= 0.4
    assert w.silence_s >= 0.4 and w.wall_s >= times[-1]
    assert w.silence_after in ("", "a")  # the interpreter's start-up may be the longer gap
    assert w.summary()["lines"] == 4
    assert w.cpu_s > 0  # the interpreter's start-up at least


def test_watch_env_entries_are_added_and_removed(monkeypatch):
    monkeypatch.setenv("QUADATT_WATCH_GONE", "x")
    code = ("import os; print(os.environ.get('QUADATT_WATCH_NEW'), "
            "'QUADATT_WATCH_GONE' in os.environ)")
    w = watch([sys.executable, "-c", code],
              env={"QUADATT_WATCH_NEW": "here", "QUADATT_WATCH_GONE": None})
    assert [s for _, s in w.lines] == ["here False"]


def _fake(figures):
    """A ``run`` for plan_cases: the next (wall, first, silence) of ``figures`` per call."""
    calls = []

    def run(cache_dir, work_dir):
        calls.append((cache_dir, work_dir))
        wall, first, silence = figures[len(calls) - 1]
        return Watched(0, wall, first, silence, "", [(first, "x")], cpu_s=2 * wall)
    return run, calls


def test_plan_rows_alternate_cold_and_warm_on_one_cache_per_pair():
    # (wall, first output, longest silence): cold, warm, cold, warm, cold, warm
    figs = [(50.0, 1.0, 9.0), (20.0, 0.5, 4.0), (70.0, 3.0, 20.0), (25.0, 0.6, 5.0),
            (55.0, 1.5, 11.0), (22.0, 0.4, 3.0)]
    run, calls = _fake(figs)
    cases = plan_cases(run=run)
    rows = measure(cases, repeats=1, say=_quiet)
    assert len(calls) == 6  # measured once for all five rows
    caches = [c for c, _ in calls]
    assert caches[0] == caches[1] and caches[2] == caches[3] and caches[0] != caches[2]
    assert [w.rsplit("/", 1)[1] for _, w in calls] == ["cold", "warm"] * 3
    wall, first, cold_silence, warm_silence, cpu = rows
    assert (wall["value"], wall["baseline"]) == (55.0, 22.0)
    assert wall["ratio"] == pytest.approx(statistics.median([50 / 20, 70 / 25, 55 / 22]))
    assert wall["target"] == COLD_LIMIT_S and wall["ok"] is True
    assert (first["value"], first["target"], first["ok"]) == (1.5, FIRST_OUTPUT_LIMIT_S, True)
    assert (cold_silence["value"], cold_silence["target"]) == (11.0, SILENCE_LIMIT_S)
    assert warm_silence["value"] == 4.0 and warm_silence["ok"] is True
    assert (cpu["value"], cpu["baseline"], cpu["ok"]) == (110.0, 44.0, None)


def test_plan_rows_quick_is_one_pair_and_a_slow_cold_run_is_not_ok():
    run, calls = _fake([(80.0, 2.5, 30.0), (20.0, 0.5, 4.0)])
    wall, first, silence, _, _ = measure(plan_cases(quick=True, run=run), repeats=1, quick=True,
                                      say=_quiet)
    assert len(calls) == 2
    assert wall["ratio"] == pytest.approx(4.0) and wall["ok"] is False
    assert first["ok"] is False and silence["ok"] is False


def test_a_failing_plan_run_raises_with_its_exit_code(tmp_path):
    with pytest.raises(RuntimeError, match="exited with 2") as exc:
        quick_plan_run(str(tmp_path / "numba"), str(tmp_path / "w"), extra=("--runs", "0"))
    assert "--runs" in str(exc.value)


def test_rl_rows_measure_the_adapter_and_dummyvecenv():
    pytest.importorskip("stable_baselines3")
    from experiments.bench.sb3 import TARGET, sb3_cases

    cases = sb3_cases(quick=True, num_envs=4, horizon=0.02)
    assert [c.key for c in cases] == ["sb3_adapter", "sb3_adapter_threads"]
    rows = measure(cases, repeats=1, say=_quiet)
    for r in rows:
        assert r["unit"] == "steps/s" and r["target"] == TARGET
        assert r["value"] > 0 and r["baseline"] > 0 and math.isfinite(r["ratio"])
        assert r["ok"] == (r["ratio"] >= TARGET)
        assert "4 envs" in r["name"] and "DummyVecEnv" in r["name"]


def test_watch_kills_a_command_past_its_timeout():
    with pytest.raises(subprocess.TimeoutExpired):
        watch([sys.executable, "-c", "import time; time.sleep(30)"], timeout=1.0)


def test_the_leaderboard_heartbeat_speaks_only_into_silence(monkeypatch):
    import time

    from experiments.runtime.progress import Progress

    monkeypatch.setattr(Progress, "EVERY_S", 0.6)
    got = []
    beat = Progress(got.append, "quadatt leaderboard")
    beat.stage = lambda: "compiling the kernel (inlining)"
    for _ in range(6):                      # talking every 0.2 s: no heartbeat
        beat.say("work")
        time.sleep(0.2)
    assert got == ["work"] * 6
    time.sleep(1.6)                         # silent: at least one heartbeat, naming the stage
    beat.close()
    beats = got[6:]
    assert beats and all(b.startswith("quadatt leaderboard")
                         and "compiling the kernel (inlining)" in b for b in beats)
    n = len(got)
    time.sleep(1.2)
    assert len(got) == n                    # stopped
