# Small diffusion policy trained on the 2-core CPU for the shipped policy (policies/spine3-small).
# Same windows (16 / 2 / 8), noise schedule and optimiser as configs/diffusion.yaml; a narrower
# UNet (1.3 M parameters instead of 67 M), a shorter schedule, 4 re-retargeted copies per demo,
# and no validation split (4 demos of 4 different tasks: holding one out would drop a task).
policy:
  n_obs_steps: 2
  horizon: 16
  n_action_steps: 8
  obs_features: [actuation, fingertip_actual, ee_pose, object_pose]
  diffusion_step_embed_dim: 64
  down_dims: [32, 64, 128]
  kernel_size: 5
  n_groups: 8
  num_train_timesteps: 100
  inference_scheduler: ddpm
  beta_schedule: squaredcos_cap_v2
  clip_sample: true
  prediction_type: epsilon
train:
  epochs: 150
  batch_size: 256
  lr: 1.0e-4
  betas: [0.95, 0.999]
  weight_decay: 1.0e-6
  warmup_steps: 300
  ema_decay: 0.999
  grad_clip_norm: 1.0
  val_fraction: 0.0
  seed: 0
  device: auto
  checkpoint_every_epochs: 10
  val_every_epochs: 10
augment:
  copies: 4
  seed: 0
