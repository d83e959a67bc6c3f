"""The `quadatt` command line: JSON contract, exit code 2 on bad input, plots, tuning."""
import json
import math
import subprocess
import sys

import pytest

from experiments.cli import main
from quad_att_env import make_task, paper_gains

KEYS = {"itse", "rmse", "me", "mean_e", "mae", "robustness", "max_abs_u"}


def test_simulate_json_matches_the_task(capsys):
    assert main(["simulate", "--json", "--seed", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"metrics", "cost", "diverged"}
    assert set(out["metrics"]) == {"roll", "pitch", "yaw"}
    for ch in out["metrics"].values():
        assert KEYS <= set(ch)
    assert out["diverged"] is False
    assert out["cost"] == pytest.approx(make_task("paper-step", seed=2).evaluate(paper_gains())[0],
                                        rel=1e-15)
    assert out["cost"] == pytest.approx(sum(out["metrics"][c]["itse"] for c in out["metrics"]))


def test_simulate_cosine_cost_is_roll_itse(capsys):
    assert main(["simulate", "--json", "--reference", "paper-cosine", "--controller",
                 "smc-leso"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cost"] == out["metrics"]["roll"]["itse"]


def test_torque_limit_is_respected(capsys):
    assert main(["simulate", "--json", "--torque-limit", "paper"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["diverged"] is False
    assert out["metrics"]["roll"]["max_abs_u"] == pytest.approx(1.88454, rel=1e-12)  # f_max l
    assert out["metrics"]["yaw"]["max_abs_u"] <= 2 * 9.42270 * 0.016 + 1e-12


def test_simulate_reports_divergence(capsys):
    upper = make_task("paper-step").space.upper.tolist()
    assert main(["simulate", "--json", "--gains", json.dumps(upper)]) == 0
    out = json.loads(capsys.readouterr().out)
    # the bounded failure rule (the default): the numerical guard's run costs C_max, the ITSE
    # of errors at pi/2 on all three channels over the whole 10 s, sum_c (pi/2)^2 T^2 / 2
    assert out["diverged"] is True
    assert out["cost"] == pytest.approx(3 * (math.pi / 2) ** 2 * 10.0 ** 2 / 2, rel=1e-15)


@pytest.mark.parametrize("argv, match", [
    (["--gains", "[1, 2, 3]"], "expects 12 gains"),
    (["--gains", "not-json"], "JSON list"),
    (["--amplitude", "-1"], "amplitude"),
    (["--torque-limit", "-3"], "torque_limit"),
    (["--torque-limit", "lots"], "torque-limit"),
    (["--dt", "0.003"], "divide the horizon"),
    (["--seed", "-4"], "seed"),
])
def test_simulate_bad_input_exits_2(argv, match, capsys):
    assert main(["simulate", *argv]) == 2
    assert match in capsys.readouterr().err


def test_unknown_choice_exits_2(capsys):
    # argparse's own usage errors come back as main's return value, like every other
    for argv in (["simulate", "--controller", "pid"], ["simulate", "--gust", "storm"],
                 ["simulate", "--reference", "ramp"]):
        assert main(argv) == 2
        assert f"invalid choice: '{argv[-1]}'" in capsys.readouterr().err


def test_plot_writes_a_png(tmp_path, capsys):
    path = tmp_path / "episode.png"
    assert main(["simulate", "--horizon", "1", "--plot", str(path)]) == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_tune_beats_random_start_and_reports_json(capsys):
    assert main(["tune", "--optimizer", "cmaes", "--budget", "120", "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["evaluations"] == 120 and len(out["history"]) == 120
    assert out["best_cost"] == min(out["history"])
    # the reported gains reproduce the reported cost
    task = make_task("paper-step")
    g = [out["best_gains"][n] for n in task.space.names]
    assert task.evaluate(g)[0] == pytest.approx(out["best_cost"], rel=1e-12)


def test_console_script_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "experiments.cli", "simulate", "--horizon", "0.5"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "cost" in r.stdout


def test_bench_command_prints_ratio_rows(capsys, tmp_path):
    out_json = tmp_path / "rows.json"
    assert main(["bench", "--only", "optimizers", "--repeats", "1", "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    assert "optimizer overhead afoa" in text and "ratio" in text.splitlines()[0]
    rows = json.loads(out_json.read_text())
    assert {r["name"].split()[2] for r in rows} >= {"afoa", "foa", "iga", "random", "sobol", "de"}
    assert all(r["value"] > 0 for r in rows)


def test_bench_refuses_unknown_section(capsys):
    assert main(["bench", "--only", "gpu"]) == 2
    assert "sections must be among" in capsys.readouterr().err


@pytest.mark.parametrize("argv, match", [
    (["--optimizer", "gradient-descent"], "unknown optimizer 'gradient-descent'"),
    (["--budget", "0"], "argument --budget: must be an integer >= 1, got '0'"),
    (["--budget", "2.5"], "argument --budget: must be an integer >= 1, got '2.5'"),
    (["--gust-seeds", "1,x"], "argument --gust-seeds: must be comma-separated integers >= 0, "
                              "got '1,x'"),
    (["--gust-seeds", "-1"], "argument --gust-seeds: must be comma-separated integers >= 0, "
                             "got '-1'"),
])
def test_tune_bad_input_exits_2(argv, match, capsys):
    assert main(["tune", "--quiet", *argv]) == 2
    assert match in capsys.readouterr().err
