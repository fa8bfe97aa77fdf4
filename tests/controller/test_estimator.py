"""The complementary filter tracks the true state from the sensors a flight produces."""

from __future__ import annotations

import numpy as np
import pytest

from quadlink.common.frames import to_wire
from quadlink.config import Config
from quadlink.controller.estimator import (
    EstimatorGains,
    estimated_state,
    estimator_gps,
    estimator_init,
    estimator_predict,
)
from quadlink.simulate import simulate
from quadlink.sitl.disturbances import no_disturbance
from quadlink.sitl.plant import acceleration
from quadlink.sitl.sensors import SensorNoise, gps_reading, imu_readings

CFG = Config()
FIELD = CFG.sitl.mag_field_ned_gauss
HOME_ALT = CFG.sitl.home_alt_m


def estimate_along(run, noise: SensorNoise, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(true states, estimated states) at each control period of a logged flight."""
    rng = np.random.default_rng(seed) if not noise.off else None
    k, g, dt = EstimatorGains(), CFG.plant.g, run.dt
    truth, est = [], []
    e = None
    for i in range(len(run.log)):
        s = tuple(run.log[i, 1:13])
        w = tuple(run.log[i, 27:31])
        a = acceleration(s, w, run["t"][i], CFG.plant, no_disturbance, CFG.rotor)
        wire = to_wire(s, a, g)
        r = imu_readings(wire, FIELD, HOME_ALT, noise, rng)
        if e is None:
            p, v = gps_reading(wire, noise, rng)
            e = estimator_init(r.specific_force_frd, r.mag_frd_gauss, p, v, FIELD)
        else:
            e = estimator_predict(e, r.specific_force_frd, r.omega_frd, r.mag_frd_gauss,
                                  r.pressure_alt_m, HOME_ALT, FIELD, g, dt, k)  # fmt: skip
        if i % 25 == 0:  # GPS at 10 Hz
            p, v = gps_reading(wire, noise, rng)
            e = estimator_gps(e, p, v, 0.1, k)
        truth.append(s)
        est.append(estimated_state(e))
    return np.array(truth), np.array(est)


def angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    return np.abs(np.arctan2(np.sin(d), np.cos(d)))


def test_without_noise_the_estimate_is_within_centimetres_and_a_degree():
    """What is left without noise: the GPS acceleration the attitude correction leans on is
    the difference of two fixes, 0.05 s late while the vehicle accelerates (measured: 1.4 cm,
    1.1 degrees at worst over the fixed point's transit)."""
    run = simulate(CFG, "fixed-point", "hybrid-bl", "none", duration_s=10.0)
    truth, est = estimate_along(run, SensorNoise())
    assert np.max(np.abs(est[:, :3] - truth[:, :3])) < 0.02
    assert np.max(angle_error(est[:, 3:6], truth[:, 3:6])) < np.radians(1.5)


def test_with_noise_the_estimate_stays_within_decimetres_and_a_degree():
    """MEMS-grade noise: accel 0.1 m/s^2, gyro 0.005 rad/s, mag 0.005 gauss, baro 0.05 hPa
    (about 0.4 m), GPS 0.3 m and 0.05 m/s (measured: position RMSE 0.06-0.11 m, attitude
    0.3-1.0 degree)."""
    noise = SensorNoise(accel_std=0.1, gyro_std=0.005, mag_std=0.005, baro_std=0.05,
                        gps_pos_std=0.3, gps_vel_std=0.05)  # fmt: skip
    run = simulate(CFG, "fixed-point", "hybrid-bl", "none", duration_s=20.0)
    truth, est = estimate_along(run, noise)
    after = run["t"] > 2.0
    pos_rmse = np.sqrt(np.mean((est[after, :3] - truth[after, :3]) ** 2, axis=0))
    att_rmse = np.sqrt(np.mean(angle_error(est[after, 3:6], truth[after, 3:6]) ** 2, axis=0))
    assert np.all(pos_rmse < 0.3)
    assert np.all(att_rmse < np.radians(1.5))


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_initial_attitude_from_the_accelerometer_and_magnetometer(yaw):
    from quadlink.sitl.dynamics import State

    s = State(phi=0.1, theta=-0.2, psi=yaw)
    wire = to_wire(s, (0.0, 0.0, 0.0), CFG.plant.g)
    r = imu_readings(wire, FIELD, HOME_ALT, SensorNoise(), None)
    e = estimator_init(r.specific_force_frd, r.mag_frd_gauss, wire.p_ned, wire.v_ned, FIELD)
    est = estimated_state(e)
    assert angle_error(np.array(est[3:6]), np.array(s[3:6])) == pytest.approx(0.0, abs=1e-9)
