# Tactile in-hand writing, the paper's full run (appendix B): 12 envs, 4200 transitions per
# update, 2 epochs, 8 M timesteps. Far too long for a 2-core CPU (see docs/writing.md).
env:
  num_envs: 12
  variant: full
  control_dt: 0.05
  episode_steps: 140
  sim:
    dt: 0.002
ppo:
  total_timesteps: 8000000
  num_envs: 12
  num_steps: 350
  update_epochs: 2
  num_minibatches: 4
  learning_rate: 0.0003
  hidden: 256
  seed: 0
  checkpoint_every: 5
