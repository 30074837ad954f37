ppo:
  CarLikeSLAM-LoopClose-v0:
    n_timesteps: 200000
    n_envs: 2
    normalize: true
    env_kwargs:
      decision_period: 8
    n_steps: 1024
    batch_size: 256
    learning_rate: 0.0003
    n_epochs: 5
    gamma: 0.995
    gae_lambda: 0.95
    ent_coef: 1.0e-08
    policy_kwargs:
      net_arch:
      - 128
      - 128
    clip_range: 0.2
