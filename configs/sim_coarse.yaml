# configs/sim.yaml with 8 mm finger cells (2x2 cross-section, 108 nodes / 220 tets per finger): the validated
# fast settings of the GPU benchmark and of CPU smoke runs (docs/simulation.md, "Validated settings").
num_fingers: 3
finger:
  cell: 0.008
