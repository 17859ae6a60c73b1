# Soft hand on Newton/VBD (HandSimConfig). Table IV values; see docs/simulation.md for the rest.
num_fingers: 3
base_radius: 0.03
friction: 0.6
gravity: [0.0, 0.0, -9.81]
ee_position: [0.0, 0.0, 0.2]
ee_quaternion: [0.0, 0.0, 0.0, 1.0]
ground: true
material:
  youngs_modulus: 127000.0
  poisson_ratio: 0.48
  density: 1000.0
  damping: 0.0
finger:
  soft_body: true
  radius: 0.008
  length: 0.088
  cell: 0.0053
  num_capsules: 8
  capsule_length: 0.01
  capsule_radius: 0.0025
  capsule_density: 1000.0
  tip_offset: 0.008
  joint_stiffness: 0.2
  twist_stiffness: 0.2
  joint_damping: 0.02
  coupling_radius: 0.006
  coupling_stiffness: 200.0
  coupling_damping: 0.0
  fixed_base_height: 0.001
  torque_limit: 0.05
solver:
  dt: 0.001
  substeps: 5
  iterations: 10
  particle_radius: 0.001
  rigid_gap: 0.002
  soft_contact_ke: 10000.0
  soft_contact_kd: 0.01
  shape_ke: 10000.0
  shape_kd: 10.0
  graph_capture: true
  tile_solve: null
