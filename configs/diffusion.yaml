# Diffusion policy, paper settings (SoftAct appendix F, Table V). Values only; units and meaning
# are documented on softact.policy.config (DiffusionTrainConfig, DiffusionPolicyConfig, TrainConfig).
policy:
  n_obs_steps: 2
  horizon: 16
  n_action_steps: 8
  obs_features: [actuation, fingertip_actual, ee_pose, object_pose]
  diffusion_step_embed_dim: 256
  down_dims: [256, 512, 1024]
  kernel_size: 5
  n_groups: 8
  num_train_timesteps: 100
  num_inference_steps: null
  inference_scheduler: ddpm
  beta_schedule: squaredcos_cap_v2
  clip_sample: true
  clip_sample_range: 1.0
  prediction_type: epsilon
train:
  epochs: 3000
  batch_size: 256
  lr: 1.0e-4
  betas: [0.95, 0.999]
  weight_decay: 1.0e-6
  warmup_steps: 500
  ema_decay: 0.999
  ema_power: 0.75
  grad_clip_norm: 1.0
  val_fraction: 0.1
  seed: 0
  device: auto
  checkpoint_every_epochs: 50
  val_every_epochs: 10
augment:
  copies: 0
