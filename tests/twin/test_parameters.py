import math

import numpy as np
import pytest

import twintune as tt


def test_derived_quantities_of_table_one():
    a = tt.AxisParameters()
    assert a.r_t == pytest.approx(1.0610e-3, rel=1e-4)
    assert a.r_t == pytest.approx(a.NP123 / (2 * math.pi * a.NP121), rel=1e-12)
    assert a.K_S == pytest.approx(81.25, rel=1e-3)
    assert a.B_S == pytest.approx(0.0554, rel=1e-3)
    assert a.omega_02 / (2 * math.pi) == pytest.approx(109.5, rel=1e-3)
    assert a.D_2 == pytest.approx(a.B_S * a.J_total / (2 * a.J_M * a.J_L * a.omega_02))
    assert a.b == pytest.approx(0.0115, rel=1e-2)
    assert a.NP1 == pytest.approx(144.8, rel=1e-3)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"J_M": 0.0}, "axis.J_M must be > 0, got 0.0"),
        ({"J_L": -1.0}, "axis.J_L must be > 0, got -1.0"),
        ({"NP121": 0}, "axis.NP121 must be >= 1, got 0"),
        ({"NP122": 2.5}, "axis.NP122 must be a whole number, got 2.5"),
        ({"F_C": float("nan")}, "axis.F_C must be a finite number, got nan"),
        ({"D_1": "high"}, "axis.D_1 must be a finite number, got 'high'"),
        ({"NP123": 0.03}, "axis.NP123 must equal"),
    ],
)
def test_axis_validation_names_key_and_value(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        tt.AxisParameters(**kwargs)


def test_control_sampling_times_must_be_whole_multiples():
    with pytest.raises(ValueError, match="whole multiple"):
        tt.ControlSettings(T_s1=200e-6)
    assert tt.ControlSettings(T_s1=500e-6).rate == 8


def test_sensing_feedback_choice():
    with pytest.raises(ValueError, match="sensing.feedback must be one of 'load', 'motor'"):
        tt.SensingParameters(feedback="scale")


def test_parameters_are_immutable():
    a = tt.AxisParameters()
    with pytest.raises(AttributeError):
        a.J_M = 1.0  # type: ignore[misc]


def test_gain_presets_are_the_papers_vectors():
    ft = tt.Gains.preset("paper-ft").to_array()
    gwo = tt.Gains.preset("paper-gwo").to_array()
    np.testing.assert_array_equal(ft, [66.67, 0.29, 0.008, 0.718, 0.008, 0.1288])
    np.testing.assert_array_equal(gwo, [75.00, 0.2632, 0.0012, 0.4368, 0.04393, 0.00231])


def test_gains_parse():
    assert tt.Gains.parse("paper-gwo") == tt.Gains.preset("paper-gwo")
    g = tt.Gains.parse("70, 0.3, 0.004, 0.5, 0.01, 0.1")
    assert g.Kp_pos == 70 and g.f_H == 0.1
    with pytest.raises(ValueError, match="six comma-separated"):
        tt.Gains.parse("1,2,3")
    with pytest.raises(ValueError, match="six numbers"):
        tt.Gains.parse("1,2,3,4,5,x")
    with pytest.raises(ValueError, match="gains.PP3 must be >= 0"):
        tt.Gains.parse("1,2,3,4,-5,6")
    with pytest.raises(ValueError, match="unknown gain preset 'paper'"):
        tt.Gains.preset("paper")


def test_gains_round_trip_array():
    g = tt.Gains.preset("paper-ft")
    assert tt.Gains.from_array(g.to_array()) == g
