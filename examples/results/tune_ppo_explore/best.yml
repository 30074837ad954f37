ppo:
  CarLikeSLAM-Explore-v0:
    n_timesteps: 200000
    n_envs: 2
    normalize: true
    env_kwargs:
      decision_period: 8
    n_steps: 256
    batch_size: 64
    learning_rate: 0.00043142007849475726
    n_epochs: 5
    gamma: 0.99
    gae_lambda: 0.9
    ent_coef: 6.1969432223780064e-06
    policy_kwargs:
      net_arch:
      - 128
      - 128
    clip_range: 0.1
