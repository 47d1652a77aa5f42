"""The acceptance tests of the model page §7: they fail on a wrong model."""

import numpy as np
import pytest
import scipy.signal as sig

import twintune as tt

T_S2 = 62.5e-6


def rms_rel(a: np.ndarray, b: np.ndarray) -> float:
    """RMS of the difference relative to the RMS of ``b``."""
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def _linear_twin() -> tt.Twin:
    """No backlash, no friction, ideal current loop: the plant of eqs. (3) and (4)."""
    return tt.Twin(
        tt.TwinConfig().replace(axis={"b_lin": 0.0, "F_C": 0.0, "F_V": 0.0, "tau_i": 0.0})
    )


def _zoh_response(num, den, u, dt):
    """Exact ZOH discretization of num/den, the output after each held input sample."""
    A, B, C, D = sig.tf2ss(num, den)
    Ad, Bd, Cd, Dd, _ = sig.cont2discrete((A, B, C, D), dt, method="zoh")
    x = np.zeros(Ad.shape[0])
    y = np.empty(u.size)
    for k, uk in enumerate(u):
        x = Ad @ x + Bd[:, 0] * uk
        y[k] = (Cd @ x)[0] + Dd[0, 0] * uk
    return y


@pytest.fixture(scope="module")
def prbs_torque():
    rng = np.random.default_rng(7)
    t = np.repeat(rng.choice([-0.5, 0.5], 2500), 16)  # 2.5 s, 1 ms PRBS-like torque (N m)
    return t - t.mean()


def _eq3(a: tt.AxisParameters):
    num = np.array([1.0, 2 * a.D_1 * a.omega_01, a.omega_01**2]) / a.J_M
    den = np.polymul([1.0, 0.0], [1.0, 2 * a.D_2 * a.omega_02, a.omega_02**2])
    return num, den


def test_linear_limit_motor_speed_matches_eq3(prbs_torque):
    twin = _linear_twin()
    w_M, _ = twin.plant_response(prbs_torque, T_S2)
    num, den = _eq3(twin.config.axis)
    expected = _zoh_response(num, den, prbs_torque, T_S2)
    assert rms_rel(w_M, expected) < 0.005


def test_linear_limit_load_speed_matches_eq4(prbs_torque):
    twin = _linear_twin()
    a = twin.config.axis
    _, w_L = twin.plant_response(prbs_torque, T_S2)
    num3, den3 = _eq3(a)
    num4 = [2 * a.D_1 * a.omega_01, a.omega_01**2]
    den4 = [1.0, 2 * a.D_1 * a.omega_01, a.omega_01**2]
    # w_L/T = H3 * H4; the common factor (s^2 + 2 D1 w01 s + w01^2) cancels exactly
    num = np.polymul(num3, num4)
    den = np.polymul(den3, den4)
    expected = _zoh_response(num, den, prbs_torque, T_S2)
    assert rms_rel(w_L, expected) < 0.005


def test_linear_limit_fails_on_a_wrong_plant(prbs_torque):
    """The eq. (3) check is sharp: 3 % more motor inertia is already caught."""
    twin = _linear_twin().with_config(axis={"J_M": 2.9e-4 * 1.03})
    w_M, _ = twin.plant_response(prbs_torque, T_S2)
    num, den = _eq3(tt.AxisParameters())
    assert rms_rel(w_M, _zoh_response(num, den, prbs_torque, T_S2)) > 0.005


@pytest.mark.parametrize("preset", ["paper-ft", "paper-gwo"])
def test_default_n_sub_is_converged(preset, default_ref):
    """Model page §2: default n_sub within 1 % of 4 n_sub on maxE, ITAE and IAU."""
    n_sub = tt.SimulationSettings().n_sub
    g = tt.Gains.preset(preset)
    coarse = tt.Twin().simulate(g, default_ref).metrics
    fine = (
        tt.Twin(tt.TwinConfig().replace(simulation={"n_sub": 4 * n_sub}))
        .simulate(g, default_ref)
        .metrics
    )
    for name in ("max_error", "itae", "iau"):
        assert abs(getattr(coarse, name) / getattr(fine, name) - 1) < 0.01, name
    if n_sub > 1:  # and it is the smallest such value
        smaller = (
            tt.Twin(tt.TwinConfig().replace(simulation={"n_sub": n_sub - 1}))
            .simulate(g, default_ref)
            .metrics
        )
        assert any(
            abs(getattr(smaller, n) / getattr(fine, n) - 1) >= 0.01
            for n in ("max_error", "itae", "iau")
        )


def _ramp(level: float, n: int = 48000, ramp: int = 16000) -> np.ndarray:
    return level * np.minimum(1.0, np.arange(n) / ramp)


@pytest.mark.parametrize("fraction", [0.5, 0.9, 0.99])
def test_karnopp_load_sticks_below_coulomb_friction(fraction):
    twin = tt.Twin()
    a = twin.config.axis
    _, _, states = twin.plant_states(_ramp(fraction * a.F_C), T_S2)
    assert np.all(states[:, 2] == 0.0)  # the load never moves
    assert np.all(states[:, 3] == 0.0)
    # the shaft is wound up exactly to carry the torque: K d = T
    wind = states[-1, 0] - states[-1, 2] - a.b / 2
    assert wind == pytest.approx(fraction * a.F_C / a.K_S, rel=1e-6)


@pytest.mark.parametrize("fraction", [1.01, 1.2, 2.0])
def test_karnopp_load_slides_above_coulomb_friction(fraction):
    twin = tt.Twin()
    a = twin.config.axis
    _, w_L, _ = twin.plant_states(_ramp(fraction * a.F_C), T_S2)
    t = np.arange(1, w_L.size + 1) * T_S2
    late = t > 2.0
    accel = np.polyfit(t[late], w_L[late], 1)[0]
    assert accel == pytest.approx((fraction - 1) * a.F_C / a.J_total, rel=1e-3)


def test_friction_does_not_chatter_at_zero_crossing():
    """A 2 Hz torque of twice F_C: the load reverses twice a period, no more."""
    twin = tt.Twin()
    a = twin.config.axis
    t = np.arange(int(2.0 / T_S2)) * T_S2
    _, w_L = twin.plant_response(2 * a.F_C * np.sin(2 * np.pi * 2.0 * t), T_S2)
    s = np.sign(w_L)
    s = s[s != 0]
    assert np.sum(s[1:] != s[:-1]) == 7  # 8 half-periods of motion: 7 reversals
    assert np.all(np.abs(w_L) < 1e3)


def _energy(a: tt.AxisParameters, states: np.ndarray) -> np.ndarray:
    delta = states[:, 0] - states[:, 2]
    half = a.b / 2
    d = np.where(delta > half, delta - half, np.where(delta < -half, delta + half, 0.0))
    return 0.5 * a.J_M * states[:, 1] ** 2 + 0.5 * a.J_L * states[:, 3] ** 2 + 0.5 * a.K_S * d**2


def test_backlash_contact_creates_no_energy_with_damping():
    twin = tt.Twin(tt.TwinConfig().replace(axis={"F_C": 0.0}))
    a = twin.config.axis
    _, _, states = twin.plant_states(np.zeros(100_000), T_S2, state=[0.0, 1.0, 0.0, 0.0])
    e = _energy(a, states)
    e0 = 0.5 * a.J_M * 1.0**2
    assert e.max() <= e0 * (1 + 1e-5)
    assert e[-1] < 0.7 * e0  # the damped contact dissipates


def test_backlash_contact_creates_no_energy_without_damping():
    """Elastic impacts: over 1500 contacts the free-flight energy does not grow.

    Each impact's exit carries the integrator's O(h) timing error (a bounded, periodic
    wobble of about 1e-4 of the energy); what must not happen is a drift upwards.
    """
    twin = tt.Twin(tt.TwinConfig().replace(axis={"F_C": 0.0, "D_1": 0.0}))
    a = twin.config.axis
    _, _, states = twin.plant_states(np.zeros(400_000), T_S2, state=[0.0, 1.0, 0.0, 0.0])
    free = np.abs(states[:, 0] - states[:, 2]) < a.b / 2
    starts = np.flatnonzero(np.diff(free.astype(int)) == 1) + 1  # each free flight
    assert starts.size > 1000
    e0 = 0.5 * a.J_M
    rel = _energy(a, states)[starts] / e0 - 1
    assert np.max(np.abs(rel)) < 5e-4
    half = rel.size // 2
    assert rel[half:].mean() <= rel[:half].mean() + 1e-6  # no upward drift


def test_contact_never_pulls():
    """Separating masses: the shaft torque is never negative for positive wind-up."""
    twin = tt.Twin(tt.TwinConfig().replace(axis={"F_C": 0.0}))
    a = twin.config.axis
    # start in contact, the motor moving away from the load faster than the spring relaxes
    start = [a.b / 2 + 1e-4, -5.0, 0.0, 0.0]
    _, _, states = twin.plant_states(np.zeros(400), T_S2, state=start)
    # until the motor reaches the far side of the gap, the load can only be pushed forward
    far = np.flatnonzero(states[:, 0] - states[:, 2] <= -a.b / 2)
    assert far.size and far[0] > 20
    assert np.all(np.diff(states[: far[0], 3]) >= 0.0)
    assert states[0, 3] == 0.0  # the damper alone would have pulled it back at once


def test_position_hold_limit_cycle_within_backlash(paper_gains):
    ref = tt.references.point_to_point(distance=1e-3, dwell=2.0, moves=1)
    for gains in paper_gains.values():
        res = tt.Twin().simulate(gains, ref)
        assert not res.metrics.aborted
        hold = res.traces.t > res.traces.t[-1] - 1.0
        x = res.traces.x[hold]
        assert np.ptp(x) <= tt.AxisParameters().b_lin
        assert abs(x.mean() - ref.x[-1]) <= tt.AxisParameters().b_lin
