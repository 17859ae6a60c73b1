# Newton backend (SolverMuJoCo on MuJoCo's C backend, 5 ms physics step): the CPU run of
# docs/writing.md. Same task and network as writing_quick.yaml; 40 updates of 4200 transitions
# (168 k steps), about 40 min of a shared 2-core CPU (~60 s per update at load average 8).
env:
  num_envs: 12
  backend: newton
  variant: full
  control_dt: 0.05
  episode_steps: 140
ppo:
  total_timesteps: 168000
  num_envs: 12
  num_steps: 350
  update_epochs: 2
  num_minibatches: 4
  learning_rate: 0.0003
  hidden: 256
  seed: 0
  checkpoint_every: 1
