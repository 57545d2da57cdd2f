"""The generated human velocities (robots/human/compiled.py) against the numpy model."""

from __future__ import annotations

import re

import numpy as np
import pytest

from robots.errors import ScenarioError
from robots.human import HumanModel, random_scenario_spec
from robots.human.compiled import CapsuleVelocities, capsule_velocities
from robots.human.model import Anthropometry
from robots.human.scenario import _check_bounds, build_scenario, load_scenario


def _coordinates(rng, k):
    q = rng.uniform(-np.pi, np.pi, (k, 12))
    q[:, :2] = rng.uniform(-3.0, 3.0, (k, 2))
    return q, rng.uniform(-3.0, 3.0, (k, 12))


@pytest.mark.parametrize("body", [Anthropometry(), Anthropometry(
    upper_arm_length=0.4, forearm_length=0.3, shoulder_half_width=0.25, torso_length=0.6,
    head_offset=0.1, hand_length=0.2, hand_radius=0.04, pelvis_half_width=0.12)])
def test_the_generated_velocities_are_the_numpy_models(body):
    """Every end point of every capsule, over random poses and rates and more than one
    block (1200 instants), for the default person and another: within 1e-13 m/s of the
    complex-step velocities of the numpy model.  Sabotage: the right arm's abduction not
    mirrored (``sign * a[1]`` -> ``a[1]``), fails (seen); so does the hand's axis ending
    at the fingertip."""
    rng = np.random.default_rng(3)
    q, qdot = _coordinates(rng, 2500)
    _, _, V0, V1 = HumanModel(body).capsules_and_velocities(q, qdot)
    W0, W1 = CapsuleVelocities(body)(q, qdot)
    np.testing.assert_allclose(W0, V0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(W1, V1, rtol=0, atol=1e-13)
    assert np.abs(V1).max() > 1.0


def test_the_virtual_machine_gives_the_bits_of_the_generated_c():
    """A verdict must not depend on whether the machine has a compiler.  Sabotage:
    FUNCTION_FLAGS with -ffast-math, fails (seen)."""
    rng = np.random.default_rng(4)
    q, qdot = _coordinates(rng, 300)
    body = Anthropometry()
    for a, b in zip(CapsuleVelocities(body, compiled=False)(q, qdot),
                    capsule_velocities(body)(q, qdot), strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_shapes_are_refused_with_their_names():
    with pytest.raises(ValueError, match=r"shape \(k, 12\)"):
        capsule_velocities(Anthropometry())(np.zeros((4, 11)), np.zeros((4, 11)))


def _verdict(spec, compiled, window):
    sc = build_scenario(spec, check_until=0.0)          # parsed, checked on t = 0 only
    try:
        _check_bounds(sc.name, sc, 30.0, window, compiled=compiled)
    except ScenarioError as err:
        # which capsule is named where several tie (a pure translation moves every point
        # alike, mirrored arms move alike) is down to rounding: compare the rest
        return re.sub(r"the \w+ \(axis (start|end)\)", "the <capsule>", str(err))
    return None


def test_the_bounds_check_gives_the_verdict_of_the_reference():
    """The check on the generated velocities and on ``Scenario.state`` (the reference):
    the same verdicts and messages (instant, value to 1 mm/s, bound) for random scripts
    that pass and that fail, in one pass and in windows, and the library's scripts pass.
    Sabotage: the acceleration from the velocities at t and t + h only (a one-sided
    difference), the messages differ (seen)."""
    verdicts = []
    for seed in range(10):
        spec = random_scenario_spec(seed, duration=30.0)
        for window in (None, 2.0):
            verdicts.append(_verdict(spec, True, window))
            assert verdicts[-1] == _verdict(spec, False, window)
    assert 0 < verdicts.count(None) < len(verdicts)
    sc = load_scenario("paper")
    _check_bounds(sc.name, sc, 30.0, compiled=True)
