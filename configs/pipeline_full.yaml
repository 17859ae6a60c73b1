# PipelineConfig values (softact/study/pipeline.py documents every field and its unit).
# Full preset: the paper's settings, for a GPU machine.
#   softact pipeline demos/*.npz --out runs/full --preset full
# Diffusion policy as configs/diffusion.yaml (SoftAct appendix F / Table V: UNet 256-512-1024,
# DDPM-100, AdamW 1e-4, 500 warm-up steps, batch 256, 3000 epochs, EMA 0.999), one policy per
# method and seed, evaluated with DDPM-100 on 10 randomised hands; every retargeted trajectory
# also replayed open loop in the Newton FEM simulator.
methods: [softact, softact_no_refine, softact_uniform, kinematic, learned]
seeds: 5
policy_seeds: 5
# Study torque limit, N·m per joint and bending axis (softact/study/strength.py, docs/results.md):
# k Θ / J + F_max L = 0.2 × 2.873 / 7 + 5.776 × 0.080 = 0.082 + 0.462 = 0.544 N·m on the shipped demos,
# rounded up (the global SpineHandConfig default 0.05 N·m stays for the shipped policy and other tools).
torque_limit: 0.55
stiffness_scale: 0.1
length_scale: 0.05
radius_scale: 0.05
regressor_samples: 200000
regressor_neighbours: 32
contact:
  friction: 0.6
  tip_radius: 0.008
  pad_stiffness: 500.0
  pyramid_edges: 8
  margin_cap: 10.0
  hold_fraction: 0.9
  max_slip_frames: 3
  position_tolerance: 0.01
  angle_tolerance_deg: 10.0
  include_inertia: true
  closure_stride: 1
  closure_force: 1000.0
  # Coulomb stick/slip pads (softact/study/contact.py, coulomb_pad): a pad sticks where it touched while
  # its tangential force is inside the friction cone, slides kinetically outside it.
  pad_friction: coulomb
  # Finger-body capsules touch the object too (softact/study/bodies.py); pass-throughs are not contacts.
  finger_bodies: true
augment:
  copies: 24
  seed: 0
  capsule_length_scale: 0.05
  stiffness_scale: 0.1
  base_radius_scale: 0.05
  ee_translation: 0.005
  ee_rotation: 0.05
  time_scale: 0.1
diffusion:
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
    inference_scheduler: ddpm
    beta_schedule: squaredcos_cap_v2
    clip_sample: true
    prediction_type: epsilon
  train:
    epochs: 3000
    batch_size: 256
    lr: 1.0e-4
    betas: [0.95, 0.999]
    weight_decay: 1.0e-6
    warmup_steps: 500
    ema_decay: 0.999
    grad_clip_norm: 1.0
    val_fraction: 0.0
    seed: 0
    device: auto
    checkpoint_every_epochs: 50
    val_every_epochs: 10
# The policies train on the contact-resolved fingertips their rollouts observe (not a paper setting: the
# consistency of training and rollout observations; PipelineConfig.observe_contacts, default true).
observe_contacts: true
eval_hands: 10
eval_sampler: ddpm
eval_steps: 100
eval_init_noise: 0.002
replay: fem
fem:
  device: auto
  follow_ee: true
  gravity: true
  settle_time: 0.3
torch_threads: null
