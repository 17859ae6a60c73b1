"""Contact-force error against the demonstration: attribution to mapped fingers and the error itself."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from softact.study.forces import contact_fingers, demo_finger_forces, force_error
from tests.meshes import tiny_demo


def test_demo_forces_go_to_the_mapped_fingers_and_are_shared() -> None:
    """Forces sum per human finger; robot fingers sharing a human finger split it evenly."""
    demo = tiny_demo()
    fingers = contact_fingers(demo)
    # tiny_demo puts contacts at the thumb (2 N), index and middle (1 N each) tips.
    assert set(fingers.tolist()) == {0, 1, 2}
    f = demo_finger_forces(demo, np.array([0, 0, 2]))
    t = demo.contact_frame.max()
    thumb = demo.contact_force[(demo.contact_frame == t) & (fingers == 0)].sum(axis=0)
    np.testing.assert_allclose(f[t, 0], thumb / 2)
    np.testing.assert_allclose(f[t, 1], thumb / 2)
    assert np.linalg.norm(f[t, 0]) == pytest.approx(1.0, rel=1e-6)  # 2 N shared by two robot fingers
    assert np.linalg.norm(f[t, 2]) == pytest.approx(1.0, rel=1e-6)
    assert np.all(f[: demo.contact_frame.min()] == 0)
    # Without the contact_vertex extra, attribution falls back to the nearest vertex: same answer.
    again = demo_finger_forces(dataclasses.replace(demo, extras={}), np.array([0, 0, 2]))
    np.testing.assert_allclose(again, f)


def test_force_error_definition() -> None:
    """Identical forces give 0, a hand that touches nothing gives relative error 1, frames after the hold are ignored."""
    rng = np.random.default_rng(0)
    demo = rng.normal(size=(10, 3, 3))
    demo[:2] = 0.0
    assert force_error(demo, demo, 9) == {"rmse": 0.0, "rmse_magnitude": 0.0, "relative": 0.0, "frames": 8}
    none = force_error(np.zeros_like(demo), demo, 9)
    assert none["relative"] == pytest.approx(1.0) and none["frames"] == 8
    model = demo.copy()
    model[9] += 5.0
    assert force_error(model, demo, 8)["rmse"] == 0.0
    assert force_error(model, demo, 9)["rmse"] == pytest.approx(np.sqrt(3 * 25 * 3 / (8 * 3)))
