# RL Zoo hyperparameters for PPO on ReachBoom-v0 (rl_zoo3 format; `scripts/train.py --algo ppo`).
# Actions: RescaleAction onto the physical limits; observations: VecNormalize (reward left as is).
ReachBoom-v0:
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
  env_kwargs:
    reward: dense
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 8
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  n_steps: 512
  batch_size: 256
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  n_epochs: 10
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"
