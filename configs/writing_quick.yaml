# Quick preset: the same task and network, a short run (5 updates of 4200 transitions,
# about 21 k steps) that finishes in minutes on a CPU. Expect the policy to have learned little.
env:
  num_envs: 12
  variant: full
  control_dt: 0.05
  episode_steps: 140
  sim:
    dt: 0.002
ppo:
  total_timesteps: 21000
  num_envs: 12
  num_steps: 350
  update_epochs: 2
  num_minibatches: 4
  learning_rate: 0.0003
  hidden: 256
  seed: 0
  checkpoint_every: 1
