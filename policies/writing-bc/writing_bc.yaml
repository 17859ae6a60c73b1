# Behaviour-cloning warm start (softact writing bc) and a short PPO fine-tune from it
# (softact writing train --resume on the same run dir). The scripted controller that is cloned
# uses its defaults (softact.rigid.writing.scripted.ScriptedConfig).
env:
  num_envs: 12
  variant: full
  control_dt: 0.05
  episode_steps: 140
  sim:
    dt: 0.002
bc:
  steps_per_round: 8400
  dagger_rounds: 2
  epochs: 40
  augment: 4
  augment_noise: 0.05
  batch_size: 256
  learning_rate: 0.001
  log_std: -1.5
  seed: 0
ppo:
  total_timesteps: 42000
  num_envs: 12
  num_steps: 350
  update_epochs: 2
  num_minibatches: 4
  learning_rate: 0.0001
  init_log_std: -1.5
  hidden: 256
  seed: 0
  checkpoint_every: 1
