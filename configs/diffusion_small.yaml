# Small diffusion policy trained on the shared 2-core CPU for the shipped policy
# (policies/spine3-small). Same windows (16 / 2 / 8), noise schedule (DDPM-100, squaredcos_cap_v2,
# clipping, epsilon) and AdamW betas / weight decay / EMA as configs/diffusion.yaml. Differences,
# all for the CPU budget: a narrower UNet (96, 96, 128 instead of 256, 512, 1024). Its first
# stage must keep >= 2 Da = 84 channels: the decoder never sees the full-resolution skip, so all
# of the (H, Da) noise has to pass the first stride-2 convolution (down_dims[0] x H/2 values); a
# (48, 96, 192) model plateaus at loss 0.5. Batch 64 with lr 3e-4 (more updates per CPU-second), a 110-epoch
# schedule, 6 re-retargeted copies per demo, and no validation split (4 demos of 4 different
# tasks: holding one out would remove a task from training).
policy:
  n_obs_steps: 2
  horizon: 16
  n_action_steps: 8
  obs_features: [actuation, fingertip_actual, ee_pose, object_pose]
  diffusion_step_embed_dim: 64
  down_dims: [96, 96, 128]
  kernel_size: 5
  n_groups: 8
  num_train_timesteps: 100
  inference_scheduler: ddpm
  beta_schedule: squaredcos_cap_v2
  clip_sample: true
  prediction_type: epsilon
train:
  epochs: 110
  batch_size: 64
  lr: 3.0e-4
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
  copies: 6
  seed: 0
