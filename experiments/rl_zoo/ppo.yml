# RL Baselines3 Zoo hyperparameters for QuadAttitude-v0 (residual mode on torque-limited Case 1,
# the RL demo's setting: experiments/rl_demo.py, ResidualConfig). Train with
#
#   python -m rl_zoo3.train --algo ppo --env QuadAttitude-v0 --gym-packages quad_att_env \
#       -conf experiments/rl_zoo/ppo.yml
#
# The zoo builds its own DummyVecEnv of single envs (it does not take a custom VecEnv), so this
# runs the same PPO on the same env, without the native-vector-env adapter of the demo.
# Rewards are normalised by VecNormalize (the zoo cannot express the demo's fixed scale).
QuadAttitude-v0:
  env_kwargs:
    action_mode: residual
    torque_limit: paper
    residual_scale: 0.25
  n_envs: 16
  policy: 'MlpPolicy'
  n_timesteps: !!float 3e5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=[64, 64])"
