"""Rigid-hand tactile in-hand writing: tactile pads, calibration, joint system identification,
extrinsic pen-tip contact estimation, the writing environment, a compliant wrist, PPO, a scripted
reference finger controller (:mod:`.scripted`) and its behaviour-cloning warm start (:mod:`.bc`).

The environment runs on :mod:`softact.rigid.writing.sim`, a NumPy rigid-body simulator written
for this module (not Newton); see ``docs/writing.md`` for why and for the interface a Newton
backend would implement.
"""
