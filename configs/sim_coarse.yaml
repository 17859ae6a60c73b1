# A coarse, fast variant of configs/sim.yaml for CPU smoke runs (8 mm cells: 2x2 cross-section).
num_fingers: 3
finger:
  cell: 0.008
