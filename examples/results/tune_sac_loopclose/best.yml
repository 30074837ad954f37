sac:
  CarLikeSLAM-LoopClose-v0:
    n_timesteps: 100000
    n_envs: 1
    normalize: false
    env_kwargs:
      decision_period: 8
    learning_rate: 0.0002473681298101768
    buffer_size: 100000
    batch_size: 512
    learning_starts: 1000
    gamma: 0.995
    policy_kwargs:
      net_arch:
      - 64
      - 64
    tau: 0.02
    train_freq: 4
    gradient_steps: 4
