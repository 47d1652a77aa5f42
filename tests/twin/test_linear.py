"""The twin's linearisation: against the twin's own simulated response, and python-control."""

import control
import numpy as np
import pytest

import twintune as tt
from twintune.finetune import TwinMachine
from twintune.finetune._frf import coherent_band, measure_frf
from twintune.twin import loop_responses, margins, pi_response


def test_linear_plant_matches_the_simulated_frequency_response():
    """The model used for the margins is the plant the kernel simulates (below 500 Hz)."""
    cfg = tt.TwinConfig()
    frf = measure_frf(
        TwinMachine(tt.Twin(cfg)), Kp_vel=0.1, Ki_vel=0.0005, speed_offset=30.0, amplitude=0.4
    )
    band = coherent_band(frf, 0.95, 500.0)
    f = frf.f[band]
    K = np.array([[1.0, 1.0, 0.0, 0, 0, 0]])  # Kp_vel = 1, no integral: L_v is the plant
    Lv, _ = loop_responses(cfg, K, f)
    ratio = Lv[0] / frf.G[band]
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.05
    assert np.max(np.abs(np.angle(ratio, deg=True))) < 5.0


@pytest.mark.parametrize("preset", ["paper-ft", "paper-gwo"])
def test_vectorised_margins_agree_with_python_control(preset):
    K = np.vstack(
        [tt.Gains.preset(preset).to_array(), [150, 1.0, 0.026, 0, 0, 0], [150, 3.0, 0.03, 0, 0, 0]]
    )
    Lv, Lp = loop_responses(tt.TwinConfig(), K)
    f = tt.twin._linear.MARGIN_FREQUENCIES
    for L in (Lv, Lp):
        pm, gm = margins(L)
        for i in range(K.shape[0]):
            cgm, cpm, *_ = control.stability_margins(control.frd(L[i], 2 * np.pi * f))
            assert pm[i] == pytest.approx(cpm, abs=0.05)
            assert gm[i] == pytest.approx(20 * np.log10(cgm), abs=0.05)


def test_margins_of_simple_loops():
    f = tt.twin._linear.MARGIN_FREQUENCIES
    s = 2j * np.pi * f
    L = np.vstack(
        [
            100 / s,  # integrator: 90 deg, no phase crossing
            1e9 / (s * (s + 100) * (s + 1000)),
        ]
    )  # unstable third-order loop
    pm, gm = margins(L)
    assert pm[0] == pytest.approx(90.0, abs=0.1) and np.isinf(gm[0])
    assert pm[1] < 0 and gm[1] < 0
    assert pi_response(0.3, 0.0, f[:3], 62.5e-6) == pytest.approx(np.full(3, 0.3))
