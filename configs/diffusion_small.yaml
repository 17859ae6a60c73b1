# Small diffusion policy for the shipped policy (policies/spine3-small), trained on the shared
# 2-core CPU. Same windows (16 / 2 / 8), noise schedule (DDPM-100, squaredcos_cap_v2, clipping)
# and AdamW betas / weight decay / EMA as configs/diffusion.yaml. Differences, all for the CPU budget:
# - a narrow UNet (96, 96, 128 instead of 256, 512, 1024; 2.3 M parameters);
# - prediction_type: sample. The UNet's decoder never sees the full-resolution skip, so whatever the
#   output needs passes the first stride-2 convolution (down_dims[0] x H/2 = 768 values here). An
#   epsilon target is white noise, H x Da = 672 incompressible values; a clean action sequence is
#   smooth in time and compresses. Measured on one demo after 400 steps: x0 error 0.60 / 4.1 at
#   diffusion steps 50 / 90 with epsilon, 0.06 / 0.07 with sample (docs/policy.md);
# - batch 64 with lr 3e-4 (more updates per CPU-second), 300 epochs;
# - no augmentation and no validation split: the 4 demos are of 4 different tasks (holding one
#   out removes a task), and the CPU budget did not allow training on 9x the windows.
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
  prediction_type: sample
train:
  epochs: 300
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
  checkpoint_every_epochs: 50
  val_every_epochs: 10
augment:
  copies: 0
  seed: 0
