# RL Zoo hyperparameters for PPO on ReachBoom-v0 (rl_zoo3 format). Train with
#   python scripts/train.py --algo ppo --max-minutes 10
# or RL Zoo's own command line, from a checkout or an installed wheel:
#   python -m rl_zoo3.train --algo ppo --env ReachBoom-v0 --gym-packages reachboom_gym \
#     --conf-file "$(python -m studies.hyperparams ppo)"
# Wrappers (innermost first): RescaleAction maps the agent's [-1, 1] onto the physical limits
# (rad/s^2, rad/s^2, m/s^2); ActionRepeat holds each action for 5 env steps (a 0.5 s decision period:
# a reach is 12-20 decisions instead of 60-100; policies.learned.LearnedPolicy replays the hold, the
# shipped model's config.json records action_repeat). Observations are normalized by SB3's VecNormalize
# (reward left as is). Reward `reach`: -distance (m) - small effort, +10 on the success step.
# n_timesteps and the budgets count decisions (agent steps), 5 env steps each.
ReachBoom-v0:
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
    - studies.training.ActionRepeat:
        repeat: 5
  env_kwargs:
    reward: reach
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_steps: 256          # x 8 envs = 2048 decisions per update
  batch_size: 256
  gamma: 0.95           # per 0.5 s decision: a 10 s horizon, ~ the 7-10 s reaches
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  n_epochs: 10
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=[128, 128], log_std_init=-1.0)"  # initial std 0.37 of the [-1, 1] range
