# Quasi-static spine hand calibrated to the FEM finger (softact validate-sim stiffness): joint stiffness
# 0.2 N·m/rad of the FEM spine -> 0.248536 effective; the fit: hand_fem_calibrated.json
hand:
  num_fingers: 3
  base_radius: 0.03
  num_capsules: 8
  capsule_length: 0.01
  tip_offset: 0.008
  joint_stiffness: 0.248536
  torque_limit: 0.05
