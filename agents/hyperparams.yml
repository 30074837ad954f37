# Hyperparameters per algorithm and task, as RL Baselines3 Zoo keeps them. Read by
# `python -m agents.train` (override any entry with --hyperparams key=value).
#
# Special keys (the rest go to the SB3 algorithm's constructor):
#   n_timesteps   default --timesteps
#   n_envs        default --n-envs
#   normalize     VecNormalize on observations and rewards (saved with the model)
#   env_kwargs    task keyword arguments (decision_period: control steps per decision)
#   policy_kwargs passed to the policy (net_arch, ...)
#
# How they were found: the PPO values are the ones of the committed Explore run
# (examples/results/ppo_explore: n_steps 1024, batch 256, lr 3e-4, 5 epochs), moved to
# one decision per laser scan (decision_period 8), which makes an update cover 8x the
# driving; gamma 0.99 at 5 decisions/s is a 4-s horizon for the shaping terms, whose
# potential-based information term telescopes. The SAC values are SB3's usual ones with a
# 128-unit net; one run each was made (seed 0), no search on the evaluation metric:
# Explore PPO 71.1 and SAC 56.7 landmarks vs the best baseline's 42.1 (examples/results).
ppo:
  CarLikeSLAM-Explore-v0:
    n_timesteps: 200000
    n_envs: 2
    normalize: true
    env_kwargs: {decision_period: 8}
    n_steps: 1024
    batch_size: 256
    learning_rate: 3.0e-4
    n_epochs: 5
    gamma: 0.99
    gae_lambda: 0.95
    ent_coef: 0.0
    policy_kwargs: {net_arch: [128, 128]}
  CarLikeSLAM-LoopClose-v0:
    n_timesteps: 200000
    n_envs: 2
    normalize: true
    env_kwargs: {decision_period: 8}
    n_steps: 1024
    batch_size: 256
    learning_rate: 3.0e-4
    n_epochs: 5
    gamma: 0.995
    gae_lambda: 0.95
    ent_coef: 0.0
    policy_kwargs: {net_arch: [128, 128]}
sac:
  CarLikeSLAM-Explore-v0:
    n_timesteps: 100000
    n_envs: 1
    normalize: false
    env_kwargs: {decision_period: 8}
    learning_rate: 3.0e-4
    buffer_size: 100000
    batch_size: 256
    learning_starts: 1000
    gamma: 0.99
    policy_kwargs: {net_arch: [128, 128]}
  CarLikeSLAM-LoopClose-v0:
    n_timesteps: 100000
    n_envs: 1
    normalize: false
    env_kwargs: {decision_period: 8}
    learning_rate: 3.0e-4
    buffer_size: 100000
    batch_size: 256
    learning_starts: 1000
    gamma: 0.995
    policy_kwargs: {net_arch: [128, 128]}
