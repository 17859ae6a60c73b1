"""Learning-loop mechanics on very short phases (demonstration, correction pollution, replay, reuse)."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from softact.errors import ConfigError, InputError
from softact.rigid.grasp.episode import Trace

from softact.rigid.grasp.learning import GraspLab, LearningConfig
from softact.rigid.grasp.objects import get_object

SHORT = dict(simulator="numpy", demo_duration=1.0, correction_duration=1.0, eval_duration=1.0, pre_grasp_duration=0.5, k_max=2)
"""Very short phases on the NumPy stand-in (the fast backend of the unit tests)."""


def test_teacher_touch_pollutes_correction_pressures() -> None:
    """The teacher's touch raises the recorded fingertip pressures of the correction phase (same seed)."""
    means = []
    for gain in (0.0, 2.0):
        lab = GraspLab(get_object("box"), LearningConfig(touch_gain=gain, **SHORT), seed=3)
        model = lab.fit(lab.demonstrate())
        means.append(lab.correct(model).s.mean())
    assert means[1] > means[0] + 2.0


def test_refine_and_reuse_produce_models_in_data_layout() -> None:
    """One round gives Ω̃ and Ω with 19-D means; the replay holds the object; a model reused on another object evaluates."""
    lab = GraspLab(get_object("small_can"), LearningConfig(**SHORT), seed=0)
    m0 = lab.fit(lab.demonstrate())
    corrected = lab.correct(m0)
    replay = lab.self_demonstrate(corrected)
    assert replay.theta.shape[0] == corrected.theta.shape[0]
    assert replay.in_contact.all(axis=1).mean() > 0.9 and not replay.dropped.any()
    tilde, full = lab.refine(m0)
    assert tilde.means_.shape[1] == full.means_.shape[1] == 19
    other = GraspLab(get_object("big_can"), LearningConfig(**SHORT), seed=1)
    metrics = other.evaluate(full)
    assert 0.0 <= metrics["time_in_fc"] <= 100.0 and np.isfinite(metrics["contact_error"])


def _lost(trace: Trace, valid: int) -> Trace:
    """A copy of ``trace`` whose fingertips touch in only the first ``valid`` samples."""
    contact = trace.in_contact.copy()
    contact[valid:] = False
    return dataclasses.replace(trace, in_contact=contact)


def test_fit_refuses_too_few_valid_samples_and_refine_keeps_the_previous_model(monkeypatch, caplog) -> None:
    """fit raises InputError with the counts below 20 valid samples; refine then keeps the input model for that phase and records it."""
    lab = GraspLab(get_object("box"), LearningConfig(**SHORT), seed=0)
    demo = lab.demonstrate()
    n = demo.theta.shape[0]
    with pytest.raises(InputError, match=f"only 19 of {n} samples"):
        lab.fit(_lost(demo, 19))
    assert lab.fit(_lost(demo, 20)).means_.shape[1] == 19
    m0 = lab.fit(demo)
    correct = lab.correct
    monkeypatch.setattr(lab, "correct", lambda model: _lost(correct(model), 5))
    with caplog.at_level(logging.WARNING, logger="softact.rigid.grasp.learning"):
        tilde, full = lab.refine(m0)
    assert tilde is m0 and full is not m0
    assert lab.fallbacks == [{"phase": "correction", "valid": 5, "samples": lab.correct(m0).theta.shape[0]}]
    assert "keeping the previous model" in caplog.text


@pytest.mark.parametrize(("field", "value"), [
    ("pre_grasp_duration", -0.5), ("lambda_sigma_floor_deg", -1.0), ("lambda_sigma_floor_deg", float("nan")),
    ("corrupt_mean", -0.1), ("corrupt_std", float("inf")), ("predict_dt", 0.0), ("predict_dt", 0.015), ("sample_dt", -0.02),
])
def test_learning_config_rejects_bad_values_naming_the_field(field: str, value: float) -> None:
    """Negative, non-finite or off-grid LearningConfig values raise ConfigError naming the field."""
    with pytest.raises(ConfigError, match=f"^{field}:"):
        LearningConfig(**{field: value})
    LearningConfig(**{field: {"predict_dt": 0.02, "sample_dt": 0.02}.get(field, 0.0)})  # a valid value of the same field passes


def test_correction_model_learns_the_polluted_pressures_and_replay_model_the_clean_ones() -> None:
    """Ω̃ is fitted on the correction phase (teacher's touch adds pressure), Ω on its replay: Ω̃ predicts higher s on every fingertip."""
    lab = GraspLab(get_object("small_can"), LearningConfig(**SHORT), seed=0)
    m0 = lab.fit(lab.demonstrate())
    traces: dict[str, Trace] = {}
    correct, replay = lab.correct, lab.self_demonstrate
    lab.correct = lambda model: traces.setdefault("correction", correct(model))  # type: ignore[method-assign]
    lab.self_demonstrate = lambda tr: traces.setdefault("replay", replay(tr))  # type: ignore[method-assign]
    tilde, full = lab.refine(m0)

    def valid_mean(tr: Trace) -> np.ndarray:
        return tr.data()[tr.in_contact.all(axis=1) & ~tr.dropped].mean(axis=0)

    # A fitted mixture's overall mean is the mean of its training data (EM): each model saw its own phase.
    np.testing.assert_allclose(tilde.weights_ @ tilde.means_, valid_mean(traces["correction"]), atol=1e-6)
    np.testing.assert_allclose(full.weights_ @ full.means_, valid_mean(traces["replay"]), atol=1e-6)
    s_tilde, s_full = (tilde.weights_ @ tilde.means_)[7:10], (full.weights_ @ full.means_)[7:10]
    assert np.all(s_tilde > s_full + 1.0)  # the teacher's touch is in Ω̃ and not in Ω
    # The replay reproduces the corrected poses (the controller tracks them without the teacher).
    assert np.rad2deg(np.abs(traces["replay"].theta - traces["correction"].theta).mean()) < 3.0


def test_eval_seed_gives_every_evaluation_the_same_perturbation() -> None:
    """With eval_seed, evaluating one model twice (between other draws) gives identical metrics; without it, each evaluation meets a new perturbation."""
    crn = GraspLab(get_object("box"), LearningConfig(**SHORT), seed=0, eval_seed=7)
    model = crn.fit(crn.demonstrate())
    first = crn.evaluate(model)
    crn.correct(model)  # consumes the lab's generator in between
    assert crn.evaluate(model) == first
    plain = GraspLab(get_object("box"), LearningConfig(**SHORT), seed=0)
    model = plain.fit(plain.demonstrate())
    assert plain.evaluate(model) != plain.evaluate(model)
