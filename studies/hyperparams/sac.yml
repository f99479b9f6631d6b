# RL Zoo hyperparameters for SAC on ReachBoom-v0 and SAC + HER on ReachBoomGoal-v0 (rl_zoo3 format).
# Train with
#   python scripts/train.py --algo sac --max-minutes 12        # or --algo sac_her
# or RL Zoo's own command line, from a checkout or an installed wheel:
#   python -m rl_zoo3.train --algo sac --env ReachBoom-v0 --gym-packages reachboom_gym \
#     --conf-file "$(python -m studies.hyperparams sac)"
# (--env ReachBoomGoal-v0 for SAC + HER). The env's action is physical (rad/s^2, rad/s^2, m/s^2);
# RescaleAction maps the agent's [-1, 1] onto it. ActionRepeat holds each action for `repeat` env steps
# of 0.1 s (policies.learned.LearnedPolicy replays the hold; the shipped model's config.json records
# action_repeat). Observations are normalized by SB3's VecNormalize (reward left as is).
# n_timesteps and the budgets count decisions (agent steps), `repeat` env steps each.
ReachBoom-v0:
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
    # [obs, q_goal - q, p_goal - p_ee] (21,): the errors given directly (config.json: observation)
    - studies.training.GoalErrorObservation
    - studies.training.ActionRepeat:
        repeat: 10      # 1 s decisions: a reach is 6-10 decisions, an episode 20
  env_kwargs:
    reward: reach       # -distance (m) - small effort, +10 on the success step (near and slow)
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 4
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.9            # per 1 s decision: a 10 s horizon, ~ the 7-10 s reaches
  tau: 0.02
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 2     # per step of the 4 envs: one update per 2 decisions
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[128, 128])"

# SAC + HER on the goal-conditioned env: sparse reward (-1 unless within 3 cm) from the env's batched
# compute_reward. ActionRepeat gives a decision the reward of its last env step, so HER's relabeled
# rewards compute_reward(achieved, desired) match the stored ones. Episodes end only on success or the
# 200-step time limit (40 decisions), and HER needs whole episodes: learning_starts (2000) > n_envs x 40.
ReachBoomGoal-v0:
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
    - studies.training.JointStateGoalObservation
    - studies.training.ActionRepeat:
        repeat: 5       # 0.5 s decisions: a reach is 12-20 decisions, an episode 40
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_envs: 4
  n_timesteps: !!float 1e6
  policy: MultiInputPolicy
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.95           # per 0.5 s decision: a 10 s horizon
  tau: 0.02
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[128, 128])"
