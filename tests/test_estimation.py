"""The state estimation of the landing: the Kalman filter's gain, the position's noise model, the delay prediction.

* The extended Kalman filter on a model that is linear (no magnet force, a constant force-bias state)
  must reach the steady-state Kalman gain that scipy's discrete algebraic Riccati solver gives for the
  same discretised system -- an independent reference for the covariance propagation and the update.
* The variance the sensors attribute to a flux-based gap must be what a Monte-Carlo run of the same noise
  and quantisation through the same position inverse gives.
* With a sensor delay, the estimate predicted over the delay must be closer to the armature's present
  position than the delayed estimate.
"""

import dataclasses

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from clapper_control.config import SimConfig
from clapper_control.models import control_magnets
from clapper_control.observer import KalmanObserver
from clapper_control.sensors import Sensors, quantise
from clapper_control.simulation import run_simulation
from clapper_control.view import MagnetView
from lpm.mechanics import TABLE_B2


@pytest.mark.parametrize("r", [1e-12, 4e-11])
def test_kalman_gain_reaches_the_riccati_gain(r):
    m, dt, q_a, q_b = TABLE_B2, 20e-6, 30.0, 1e6
    obs = KalmanObserver(m, 0.0, (1.0, 0.0, 0.0), 0.0, True, np.inf, -np.inf, accel_psd=q_a, force_psd=q_b,
                         bias_psd=q_b, gamma_sigma0=20.0, bias_sigma0=20.0)
    for _ in range(20000):
        obs.update(dt, 0.0, lambda y: 0.0, r)
    k, b, mm = m.k_N_per_m, m.b_N_s_per_m, m.m_kg
    Phi = np.array([[1.0, dt, 0.0], [-k / mm * dt, 1.0 - b / mm * dt, -dt / mm], [0.0, 0.0, 1.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    Q = np.diag([0.0, q_a * dt, q_b * dt])
    P = solve_discrete_are(Phi.T, H.T, Q, np.array([[r]]))  # the a-priori covariance of the steady state
    K = (P @ H.T / (H @ P @ H.T + r)).ravel()
    assert np.allclose(obs.K, K, rtol=1e-6, atol=0.0), (obs.K, K)
    assert np.allclose(obs.P, np.array(obs.P).T, rtol=0, atol=1e-12 * np.abs(obs.P).max())


@pytest.mark.parametrize("sensors", [{}, {"current_noise_A": 0.0, "flux_noise_Wb": 0.0, "adc_bits": 10}],
                         ids=["default", "quantisation-only"])
def test_gap_variance_is_the_noise_through_the_position_inverse(sensors):
    cfg = dataclasses.replace(SimConfig(), flux_drift_Wb_per_s=0.0, **sensors)
    ctrl = control_magnets(None).ctrl["opener"]
    view = MagnetView(ctrl, 1, None, None, 0.0)
    sens = Sensors(cfg.sensors, None, lambda: 0.0, {1: view})

    class Coil:
        sign = 1

    i, g = 6.0, 0.8e-3
    lam = ctrl.flux(g, i)
    var = sens.gap_variance(Coil(), i, lam)
    rng = np.random.default_rng(5)
    st, n = cfg.sensors, 20000
    # quantisation of a fixed value is not random: dither the true point over one LSB instead
    lsb_i, lsb_l = 2 * st.current_range_A / (1 << st.adc_bits), 2 * st.flux_range_Wb / (1 << st.adc_bits)
    gaps = [ctrl.gap_from(quantise(i + u * lsb_i + rng.normal(0, st.current_noise_A), st.current_range_A, st.adc_bits)
                          - u * lsb_i,
                          quantise(lam + w * lsb_l + rng.normal(0, st.flux_noise_Wb), st.flux_range_Wb, st.adc_bits)
                          - w * lsb_l)
            for u, w in rng.uniform(-0.5, 0.5, (n, 2))]
    mc = float(np.var(gaps))
    assert mc == pytest.approx(var, rel=0.06), (mc, var)


def _estimate_error(predict):
    cfg = dataclasses.replace(SimConfig(), sensor_delay_s=60e-6, predict_delay=predict)
    _, tr = run_simulation(cfg, 6, "random:1:5", trace=True)
    x, xe, mode = np.array(tr["x"]), np.array(tr["x_est"]), np.array(tr["mode"])
    moving = np.isin(mode, ("feedforward", "landing")) & np.isfinite(xe)
    moving[0] = False
    k = np.flatnonzero(moving)
    # a row's estimate is of the instant its control period starts, the previous row's (simulate_cycles)
    return float(np.sqrt(np.mean((xe[k] - x[k - 1]) ** 2)))


def test_delay_prediction_brings_the_estimate_to_the_present():
    """With 60 us of sensor delay the predicted estimate's RMS position error while moving, against the plant at
    the instant the controller acts, is 0.45-0.52 of the delayed one's over 6 cycles (seeds 0 and 1, measured);
    over 2 cycles the realisations spread over 0.36-0.93 (seeds 0-2)."""
    late, ahead = _estimate_error(False), _estimate_error(True)
    assert ahead < 0.6 * late, (ahead, late)


def test_the_sensor_noise_is_the_generator_s_normal_stream_in_reading_order():
    """The Hall and integrator noise of successive readings are the draws ``rng.normal(0, sigma)`` of the sensors'
    seeded generator, one per reading and channel in order -- also across the blocks the draws are taken in.
    """
    from clapper_control.sensors import NORMAL_BLOCK

    cfg = dataclasses.replace(SimConfig(), flux_drift_Wb_per_s=0.0, adc_bits=0, current_noise_A=0.05,
                              flux_noise_Wb=2e-5, seed=11)
    view = MagnetView(control_magnets(None).ctrl["opener"], 1, None, None, 0.0)

    class Coil:
        sign, mag, lam, L_ew, u = 1, None, 0.03, 0.0, 0.0

        def current(self, x):
            return 6.0

        def terminal_current(self, x, i):
            return i

    class Plant:
        x = 0.0

    sens = Sensors(cfg.sensors, Plant(), lambda: 0.0, {1: view})
    n = NORMAL_BLOCK + 300  # each reading draws two: the block boundary falls inside
    got = np.array([sens.read(Coil()) for _ in range(n)])
    rng = np.random.default_rng(11)
    want = np.array([(6.0 + rng.normal(0.0, 0.05), 0.03 + rng.normal(0.0, 2e-5)) for _ in range(n)])
    assert np.array_equal(got, want)
