# RetargetConfig values (softact/retarget/config.py documents every field and its unit).
# Used by: softact retarget DEMO --config configs/retarget.yaml [--set stage2.delta_max=0.01]
method: softact
seed: 0
hand:
  num_fingers: 3
  base_radius: 0.03
  num_capsules: 8
  capsule_length: 0.01
  tip_offset: 0.008
  joint_stiffness: 0.2
  torque_limit: 0.05
stage1:
  heat_decay: 100.0
  heat_cutoff: 0.0001
  allocation: force
  geodesic_frame: 0
  workspace_samples: 2000
  overlap_radius: 0.006
  overlap_min_fraction: 0.05
  mismatch_penalty: 1.0
  alignment_scale: true
  alignment_angles: 24
  alignment_iterations: 10
stage2:
  refine: true
  contact_decay: 50.0
  delta_max: 0.015
  epsilon: 0.05
  force_feedforward: 0.0
  force_component: normal
  pad_radius: 0.008
  tracking_iterations: 3
  tracking_gain: 1.0
  damping: 0.02
  max_step: 0.005
  max_backtracks: 2
  tolerance: 1.0e-05
  null_space_gain: 0.05
  stall_fallback: gradient
