# RL Zoo hyperparameters for SAC on the ReachBoom envs (rl_zoo3 format; `scripts/train.py --algo sac`,
# or `python -m rl_zoo3.train --algo sac --env ReachBoom-v0 --gym-packages reachboom_gym --conf-file
# hyperparams/sac.yml`). The env's action is physical (rad/s^2, rad/s^2, m/s^2); RescaleAction maps the
# agent's [-1, 1] onto it. Observations are normalized by SB3's VecNormalize (reward left as is).
ReachBoom-v0:
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
  env_kwargs:
    reward: dense
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 500000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[128, 128])"

# SAC + HER on the goal-conditioned env (sparse reward from the env's batched compute_reward).
ReachBoomGoal-v0:
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
    - studies.training.JointStateGoalObservation
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  learning_rate: !!float 1e-3
  buffer_size: 500000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[128, 128])"
