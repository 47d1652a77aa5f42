import numpy as np
import pytest

import twintune as tt
from twintune import references as refs


def test_default_reference_shape(default_ref):
    r = default_ref
    assert r.n == 2**17 and r.duration == pytest.approx(32.768)
    assert r.x[0] == 0.0 and r.v[0] == 0.0
    assert abs(r.x[-1]) < 1e-12 and r.v[-1] == 0.0
    assert np.all(r.v[r.t < 0.5] == 0)  # rest first
    assert np.all(r.v[r.t > r.duration - 0.5] == 0)  # and at the end
    accel = np.diff(r.v) / r.T_s1
    assert np.max(np.abs(accel)) <= 1.0 + 1e-6
    assert 0.08 < np.max(np.abs(r.v)) <= 0.1  # the 6 m/min moves
    assert r.reversals.size > 50


def test_velocity_is_the_derivative_of_position(default_ref):
    r = default_ref
    mid = (r.v[1:] + r.v[:-1]) / 2
    assert np.max(np.abs(np.diff(r.x) / r.T_s1 - mid)) < 2e-4  # m/s, at 250 us steps


def test_point_to_point_is_jerk_limited_and_reaches_target():
    r = refs.point_to_point(distance=10e-3, feed=0.1, a_max=1.0, j_max=50.0, moves=2)
    assert r.x.max() == pytest.approx(10e-3, abs=1e-12)
    assert r.x[-1] == pytest.approx(0.0, abs=1e-12)
    a = np.gradient(r.v, r.T_s1)
    assert np.max(np.abs(a)) <= 1.0 + 1e-3
    assert np.max(np.abs(np.diff(a) / r.T_s1)) <= 50.0 * 1.05


def test_long_move_cruises_at_feed():
    r = refs.point_to_point(distance=0.1, feed=0.1, moves=1)
    assert np.max(r.v) == pytest.approx(0.1, rel=1e-9)


def test_circle_projection():
    r = refs.circle(radius=5e-3, feed=refs.M_PER_MIN, periods=1, rest=0.0)
    assert r.x.max() == pytest.approx(10e-3, rel=1e-6)
    assert np.max(np.abs(r.v)) == pytest.approx(refs.M_PER_MIN, rel=1e-6)


def test_head():
    r = refs.default().head(1.0)
    assert r.n == 4000
    with pytest.raises(refs.ReferenceError, match="head duration"):
        refs.default().head(100.0)


def test_csv_round_trip(tmp_path):
    src = refs.circle(periods=1)
    path = tmp_path / "ref.csv"
    data = np.column_stack([src.t, src.x, src.v])
    np.savetxt(path, data, delimiter=",", header="time,position,velocity", comments="")
    r = refs.from_csv(path)
    assert r.n == src.n
    np.testing.assert_allclose(r.x, src.x, atol=1e-15)
    np.testing.assert_allclose(r.v, src.v, atol=1e-15)


def test_csv_without_header_and_velocity_is_resampled(tmp_path):
    t = np.linspace(0, 1, 1001)  # 1 ms samples
    path = tmp_path / "ref.csv"
    np.savetxt(path, np.column_stack([t, 1e-3 * t**2]), delimiter=",")
    r = refs.from_csv(path)
    assert r.n == 4001
    assert r.x[2000] == pytest.approx(1e-3 * 0.5**2, rel=1e-3)
    assert r.v[2000] == pytest.approx(2e-3 * 0.5, rel=1e-3)


@pytest.mark.parametrize(
    "content, message",
    [
        ("", "empty"),
        ("time,pos_mm\n0,1\n1,2\n", "missing column 'position'"),
        ("time,position\n0,0\n0.5,1\n0.4,2\n", "time must increase strictly; it does not at row 4"),
        ("time,position\n0,0\n1,nan\n", "row 3 has a NaN"),
        ("time,position\n0,0\n1,abc\n", "row 3, column 'position': 'abc' is not a number"),
        ("time,position\n0,0\n", "at least 2 data rows"),
        ("time,position\n0,0\n1\n", "row 3 has 1 columns, expected 2"),
    ],
)
def test_bad_csv_files(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(refs.ReferenceError, match=message):
        refs.from_csv(path)


def test_by_name():
    assert refs.by_name("circle").name.startswith("circle")
    with pytest.raises(refs.ReferenceError, match="unknown reference 'square'; allowed: default"):
        refs.by_name("square")
    with pytest.raises(refs.ReferenceError, match="does not exist"):
        refs.by_name("missing.csv")


def test_reference_validation():
    with pytest.raises(refs.ReferenceError, match="equal length"):
        tt.Reference("x", np.zeros(3), np.zeros(4))
    with pytest.raises(refs.ReferenceError, match="non-finite"):
        tt.Reference("x", np.array([0.0, np.inf]), np.zeros(2))
