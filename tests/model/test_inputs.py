"""Human joystick models and reference trajectories."""

import numpy as np
import pytest

from usv_verify.errors import InvalidParameter
from usv_verify.model.human import DEFAULT_GAIN, Joystick, joystick_force
from usv_verify.model.reference import Reference


def test_constant_and_step():
    j = Joystick(kind="constant", level=[1.0, -0.5, 0.0])
    np.testing.assert_array_equal(j.evaluate(3.0), [[1.0, -0.5, 0.0]])
    s = Joystick(kind="step", level=[0, 0, 0], level2=[0, 1, 0], t_switch=2.0)
    np.testing.assert_array_equal(s.evaluate(1.999), [[0, 0, 0]])
    np.testing.assert_array_equal(s.evaluate(2.0), [[0, 1, 0]])


def test_ramp_and_sinusoid_are_clipped_to_the_lever_range():
    r = Joystick(kind="ramp", level=[0, 0, 0], level2=[1, -1, 0.5], t_start=1.0, t_switch=3.0)
    np.testing.assert_allclose(r.evaluate(2.0), [[0.5, -0.5, 0.25]])
    np.testing.assert_allclose(r.evaluate(10.0), [[1, -1, 0.5]])
    s = Joystick(kind="sinusoid", level=[0.8, 0, 0], amplitude=[0.5, 0, 0], omega=1.0)
    assert s.evaluate(np.pi / 2)[0, 0] == 1.0  # 1.3 clipped


def test_piecewise_sequence_is_held_on_each_interval():
    vals = np.array([[[1, 0, 0], [0, 1, 0], [0, 0, -1]], [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]], float)
    p = Joystick(kind="piecewise", times=[0.0, 1.0, 2.5], values=vals)
    assert p.batch == 2
    np.testing.assert_array_equal(p.evaluate(0.5), vals[:, 0])
    np.testing.assert_array_equal(p.evaluate(1.0), vals[:, 1])
    np.testing.assert_array_equal(p.evaluate(99.0), vals[:, 2])
    np.testing.assert_array_equal(p.take([1]).evaluate(0.0), vals[1:, 0])


@pytest.mark.parametrize(
    "kwargs, name",
    [
        pytest.param(dict(kind="constant", level=[2, 0, 0]), "level", id="lever-out-of-range"),
        pytest.param(dict(kind="constant", level=[np.nan, 0, 0]), "level", id="lever-nan"),
        pytest.param(dict(kind="wobble"), "kind", id="unknown-kind"),
        pytest.param(dict(kind="ramp", t_start=2.0, t_switch=1.0), "t_switch", id="ramp-backwards"),
        pytest.param(dict(kind="piecewise", times=[0.5, 1.0], values=np.zeros((2, 3))), "times",
                     id="piecewise-not-from-0"),
        pytest.param(dict(kind="piecewise", times=[0.0, 1.0], values=np.zeros((3, 3))), "values",
                     id="piecewise-shape"),
    ],
)
def test_invalid_joystick_names_the_parameter(kwargs, name):
    with pytest.raises(InvalidParameter, match=name):
        Joystick(**kwargs)


def test_force_gain():
    np.testing.assert_allclose(joystick_force([[1, -1, 1]]), [DEFAULT_GAIN * [1, -1, 1]])


def test_reference_line_and_derivative():
    r = Reference.line((1.0, 2.0), 0.5, 0.1)
    eta, deta = r.evaluate(10.0)
    np.testing.assert_allclose(eta, [[1 + np.cos(0.5), 2 + np.sin(0.5), 0.5]])
    np.testing.assert_allclose(deta, [[0.1 * np.cos(0.5), 0.1 * np.sin(0.5), 0.0]])


def test_reference_derivative_matches_finite_difference():
    r = Reference(c0=[0, 0, 0], c1=[0.1, 0, 0], A=[0.2, 0.3, 0.1], w=[0.5, 0.2, 1.0], phase=[0, 1, 2])
    h = 1e-6
    fd = (r.evaluate(3.0 + h)[0] - r.evaluate(3.0 - h)[0]) / (2 * h)
    np.testing.assert_allclose(r.evaluate(3.0)[1], fd, rtol=1e-7, atol=1e-9)


def test_reference_rejects_bad_shapes():
    with pytest.raises(InvalidParameter, match="c1"):
        Reference(c0=[0, 0, 0], c1=[1, 2])
    with pytest.raises(InvalidParameter, match="finite"):
        Reference(c0=[0, np.inf, 0])
