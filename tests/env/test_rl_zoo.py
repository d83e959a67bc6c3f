"""The RL Zoo hyperparameter file: valid for SB3's PPO and the env; the zoo command runs."""
import ast
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
ZOO_FILE = ROOT / "experiments" / "rl_zoo" / "ppo.yml"


def _entry() -> dict:
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load(ZOO_FILE.read_text())["QuadAttitude-v0"]


@pytest.mark.rl
def test_zoo_hyperparameters_build_ppo_on_the_env():
    """Every key is one the zoo consumes or a PPO argument, and the values build PPO."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import quad_att_env  # noqa: F401  (what --gym-packages quad_att_env does)

    hp = dict(_entry())
    venv = make_vec_env("QuadAttitude-v0", n_envs=2, env_kwargs={**hp.pop("env_kwargs"),
                                                                 "horizon": 0.2})
    hp.pop("n_envs")
    assert hp.pop("n_timesteps") > 0
    venv = VecNormalize(venv, **ast.literal_eval(hp.pop("normalize")))
    hp["policy_kwargs"] = eval(hp["policy_kwargs"], {"dict": dict})  # the zoo's own parsing
    model = PPO(env=venv, device="cpu", **{**hp, "n_steps": 32, "batch_size": 64})
    assert venv.get_attr("spec")[0].max_episode_steps == 100
    model.learn(64)
    assert model.num_timesteps >= 64


def test_zoo_train_command_runs(tmp_path):
    pytest.importorskip("rl_zoo3")  # not in the dev/rl extras (see docs/env.md)
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "QuadAttitude-v0",
           "--gym-packages", "quad_att_env", "-conf", str(ZOO_FILE), "-n", "512",
           "--env-kwargs", "horizon:0.2", "--log-folder", str(tmp_path), "--eval-freq", "-1",
           "--seed", "0", "--device", "cpu"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert list(tmp_path.rglob("QuadAttitude-v0.zip"))
