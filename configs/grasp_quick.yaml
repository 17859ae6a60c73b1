# Quick grasp-adaptation study: same protocol, shorter trials (a few minutes on 2 CPU cores).
objects: [small_can, big_can, box, ruler]
repetitions: 3
reuse: true
corrupt: true
seed: 0
common_random_numbers: false  # true: every model of a repetition meets the same perturbation (docs/grasp.md, limitations)
learning:
  sample_dt: 0.02
  demo_duration: 2.0
  correction_duration: 6.0
  eval_duration: 4.0
  k_max: 4
