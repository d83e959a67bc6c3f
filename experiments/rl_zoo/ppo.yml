# RL Baselines3 Zoo hyperparameters for QuadAttitude-v0: residual mode on torque-limited Case 1
# with the PPO settings of the RL demo (experiments/rl_demo.py, ResidualConfig). Train with
#
#   python -m rl_zoo3.train --algo ppo --env QuadAttitude-v0 --gym-packages quad_att_env \
#       -conf experiments/rl_zoo/ppo.yml
#
# What the zoo cannot express is left out: it builds its own DummyVecEnv of single envs (not
# the native-vector-env adapter), its rewards are VecNormalize's (not the demo's reward relative
# to the base controller, scaled by 1000), and its policy acts for the whole episode (the demo
# gates it to t < 1 s). Training episodes stop after 100 steps (1 s) as in the demo
# (gym.make's max_episode_steps).
QuadAttitude-v0:
  env_kwargs:
    action_mode: residual
    torque_limit: paper
    residual_scale: 1.0
    max_episode_steps: 100
  n_envs: 16
  policy: 'MlpPolicy'
  n_timesteps: !!float 3e5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 100
  batch_size: 400
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=[64, 64])"
