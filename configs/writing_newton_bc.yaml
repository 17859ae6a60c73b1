# Newton backend (SolverMuJoCo, MuJoCo C library): the scripted controller with a firmer grip on the
# paper and its behaviour clone (softact writing bc), docs/writing.md "The method on the Newton backend".
# At the settled ~2 N grip the pads slip along the pen instead of dragging the tip over the paper;
# the scripted controller squeezes to 3 N per pad while its tip-force estimate shows contact.
# On the paper the tip sticks and slips: the fingers' tilt winds up while the pads slide along the
# pen, then the pen releases in one jump (5 mm) and jams at a large tilt. The tilt is therefore
# bounded (max_pad_offset: the amplitude of the pads' vertical offsets, from the joint angles,
# 1.12 mm; max_tip_offset: the estimated tip within 2.5 mm of the wrist axis), with the target
# velocity fed forward and twice the rigid tilt gain (docs/writing.md, "Small shapes").
# The wrist (full method) keeps the target within the fingers' reach: it translates when the target
# is farther than scripted.max_tip_offset (2.5 mm) from the wrist axis, or the estimated tip farther
# than scripted.max_step / scripted.k_p (2 mm, where the fingers' request saturates) from the target,
# with the target velocity fed forward while it does (docs/writing.md, "The wrist: keeping the target
# within the fingers' reach"). Tested to stay consistent with the scripted section.
env:
  num_envs: 12
  backend: newton
  variant: full
  control_dt: 0.05
  episode_steps: 140
  wrist:
    workspace_radius: 0.0025
    tip_tolerance: 0.002
    xy_feedforward: 1.0
scripted:
  grip_force: 3.0
  grip_gain: 0.0002
  tilt_gain: 0.112
  k_ff: 1.0
  max_tip_offset: 0.0025
  max_pad_offset: 0.00112
bc:
  steps_per_round: 8400
  dagger_rounds: 3
  epochs: 80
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
