# PipelineConfig values (softact/study/pipeline.py documents every field and its unit).
# Quick preset: the whole study on the project's 2-core CPU in under 15 minutes.
#   softact pipeline demos/*.npz --out runs/quick --preset quick [--set key=value ...]
# Retargeting uses the RetargetConfig defaults (= configs/retarget.yaml): the 3-finger spine hand.
# CPU budget choices: 5 seeds for retargeting/replay (the metrics need >= 5), one policy per
# method (seed 0), 2 perturbed copies per demo, the small UNet of configs/diffusion_small.yaml
# ((96, 96, 128), embedding 64; first stage >= 2 Da = 84 channels, docs/policy.md) with its
# prediction_type: sample, trained for a fixed budget of 650 optimiser steps (policy_steps; cosine
# schedule over those steps) at batch 32 and lr 1e-3 (about 70 CPU-s per method on this CPU),
# DDIM-10 rollouts on the 5 replay hands; Newton steps of the Coulomb pad cut to 4 (it converges in 2-3).
# Why sample prediction (2026-12-18, runs/quick5 vs runs/expA, same data and 650 steps): with epsilon
# (the paper's target) the narrow UNet ended at loss 0.45 (0.32 after 15 epochs) and its rollouts missed
# their targets by 46 mm (softact_force, kinematic: 0/20 each); with sample 0.004 and 26 / 20 mm (1/20, 4/20).
# observe_contacts: the policies train on the contact-resolved fingertips their rollouts observe (the
# retargeter saves free-space ones, 3-22 mm away on average, up to 79 mm where a pad is pushed into the
# object): softact_force 4/20 rollouts, 22.7 mm (runs/expB).
methods: [softact, softact_force, softact_no_refine, softact_uniform, kinematic, learned]
seeds: 5
policy_seeds: 1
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
  closure_stride: 4
  closure_force: 1000.0
  # Coulomb stick/slip pads (softact/study/contact.py, coulomb_pad): a pad sticks where it touched while
  # its tangential force is inside the friction cone, slides kinetically outside it.
  pad_friction: coulomb
  # Finger-body capsules touch the object too (softact/study/bodies.py); pass-throughs are not contacts.
  finger_bodies: true
  stick_iterations: 4
augment:
  copies: 2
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
    epochs: 10
    batch_size: 32
    lr: 1.0e-3
    betas: [0.95, 0.999]
    weight_decay: 1.0e-6
    warmup_steps: 50
    ema_decay: 0.999
    grad_clip_norm: 1.0
    val_fraction: 0.0
    seed: 0
    device: auto
    checkpoint_every_epochs: 5
    val_every_epochs: 5
policy_steps: 650
observe_contacts: true
eval_hands: 5
eval_sampler: ddim
eval_steps: 10
eval_init_noise: 0.002
replay: quasi-static
fem:
  device: auto
  follow_ee: true
  gravity: true
  settle_time: 0.3
# One torch thread: on the shared 2-core machine two threads made a training step 12x slower.
torch_threads: 1
