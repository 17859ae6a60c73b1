# Full grasp-adaptation study (paper-length trials). Values only; fields documented in
# softact/rigid/grasp/study.py (StudyConfig) and learning.py (LearningConfig).
objects: [small_can, big_can, box, ruler]
repetitions: 3
reuse: true
corrupt: true
seed: 0
common_random_numbers: false  # true: every model of a repetition meets the same perturbation (docs/grasp.md, limitations)
learning:
  sample_dt: 0.02
  demo_duration: 6.0
  correction_duration: 20.0
  eval_duration: 15.0
