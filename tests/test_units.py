import math

import pytest

import twintune as tt
from twintune import units


def test_position_gain():
    assert units.kp_pos_to_cnc(66.67) == pytest.approx(4.0, rel=1e-3)
    assert units.kp_pos_from_cnc(4.5) == pytest.approx(75.0)
    assert units.kp_pos_from_cnc(units.kp_pos_to_cnc(123.4)) == pytest.approx(123.4)


def test_speed_and_velocity_gain():
    assert units.rad_s_to_rpm(2 * math.pi) == pytest.approx(60.0)
    assert units.rpm_to_rad_s(3000) == pytest.approx(314.159, rel=1e-5)
    # 1 A/(rad/s): 1 rad/s = 9.549 rpm -> 1000 mA / 9.549 rpm
    assert units.kp_vel_to_ma_per_rpm(1.0) == pytest.approx(104.72, rel=1e-4)
    assert units.kp_vel_from_ma_per_rpm(units.kp_vel_to_ma_per_rpm(0.29)) == pytest.approx(0.29)


def test_integral_time():
    assert units.ki_vel_to_tn(0.29, 0.008, 62.5e-6) == pytest.approx(2.2656e-3, rel=1e-4)
    assert units.tn_to_ki_vel(0.29, 2.2656e-3, 62.5e-6) == pytest.approx(0.008, rel=1e-4)
    assert math.isinf(units.ki_vel_to_tn(0.29, 0.0, 62.5e-6))


def test_parameter_sheet():
    sheet = {row[0]: row for row in units.parameter_sheet(tt.Gains.preset("paper-ft"))}
    assert sheet["Kp_pos"][3] == pytest.approx(4.0, rel=1e-3)
    assert sheet["PP3"][3] == pytest.approx(8.0)
    assert sheet["f_H"][3] == pytest.approx(0.1288 * 60 / (2 * math.pi))
    assert sheet["Ki_vel"][3] == pytest.approx(2.2656, rel=1e-4)  # ms
