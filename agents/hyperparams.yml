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
# How they were found (`python -m agents.tune`, Optuna; studies, tables and commands in
# examples/results/tune_<algo>_<task>/): a TPE search with a median pruner, every trial
# one training seed (0) at a fraction of the final budget (PPO 40k, SAC 20k decisions),
# scored by the mean return of the deterministic policy over 10 tuning episodes (seeds
# 20000-20009, disjoint from training and from the final evaluation's 10000-10029); the
# values shipped before the search were scored as a trial of each study. Then the two
# best trials and the shipped values were retrained with more seeds (PPO 0-2, SAC 0-1)
# and the highest mean return was kept:
#   PPO Explore    13 trials; trial 9 601.6 (690, 479, 636) vs shipped 596.9 (506, 549,
#                  736): adopted, but not distinguishable from the shipped values
#   PPO LoopClose  13 trials; shipped 582.1 (627, 645, 474) vs trial 7 500.4: kept
#   SAC Explore     8 trials; trial 4 515.5 (481, 550) vs shipped 472.5 (453, 492)
#   SAC LoopClose   8 trials; trial 2 507.3 (529, 486) vs shipped 435.6 (492, 379)
# The seed-to-seed spread at these budgets (sd 30-125) is as large as the differences,
# so these are the best of a small search, not optima. n_timesteps: the final trainings'
# budgets (examples/results/*_tuned).
ppo:
  CarLikeSLAM-Explore-v0:
    n_timesteps: 400000
    # 16 batched envs x 32 steps: the tuned rollout of 512 decisions per update (it was
    # 2 worker processes x 256 steps), 4.8 min on this machine instead of 30.4
    n_envs: 16
    normalize: true
    env_kwargs: {decision_period: 8}
    n_steps: 32
    batch_size: 64
    learning_rate: 4.3142007849475726e-4
    n_epochs: 5
    gamma: 0.99
    gae_lambda: 0.9
    clip_range: 0.1
    ent_coef: 6.1969432223780064e-6
    policy_kwargs: {net_arch: [128, 128]}
  CarLikeSLAM-LoopClose-v0:
    n_timesteps: 300000
    n_envs: 2
    normalize: true
    env_kwargs: {decision_period: 8}
    n_steps: 1024
    batch_size: 256
    learning_rate: 3.0e-4
    n_epochs: 5
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 1.0e-8  # the search's floor for "0"
    policy_kwargs: {net_arch: [128, 128]}
  CarLikeSLAM-ActiveSLAM-v0:
    # not tuned: Explore's settings with a longer rollout and horizon (1200 decisions an
    # episode)
    n_timesteps: 600000
    n_envs: 16
    normalize: true
    env_kwargs: {decision_period: 8}
    n_steps: 64
    batch_size: 128
    learning_rate: 3.0e-4
    n_epochs: 5
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    policy_kwargs: {net_arch: [128, 128]}
sac:
  CarLikeSLAM-Explore-v0:
    n_timesteps: 100000
    n_envs: 1
    normalize: false
    env_kwargs: {decision_period: 8}
    learning_rate: 7.956690948773534e-4
    buffer_size: 100000
    batch_size: 256
    learning_starts: 500
    gamma: 0.995
    tau: 0.01
    train_freq: 4
    gradient_steps: 4
    policy_kwargs: {net_arch: [64, 64]}
  CarLikeSLAM-LoopClose-v0:
    n_timesteps: 100000
    n_envs: 1
    normalize: false
    env_kwargs: {decision_period: 8}
    learning_rate: 2.473681298101768e-4
    buffer_size: 100000
    batch_size: 512
    learning_starts: 1000
    gamma: 0.995
    tau: 0.02
    train_freq: 4
    gradient_steps: 4
    policy_kwargs: {net_arch: [64, 64]}
  CarLikeSLAM-ActiveSLAM-v0:
    # not tuned: Explore's settings, 4 batched envs
    n_timesteps: 150000
    n_envs: 4
    normalize: false
    env_kwargs: {decision_period: 8}
    learning_rate: 3.0e-4
    buffer_size: 150000
    batch_size: 256
    learning_starts: 2000
    gamma: 0.995
    tau: 0.01
    train_freq: 4
    gradient_steps: 4
    policy_kwargs: {net_arch: [64, 64]}
