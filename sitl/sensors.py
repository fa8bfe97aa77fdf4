"""Sensor models for the simulator's HIL messages: barometer (ISA), magnetometer, noise. Pure.

Noise and bias are off by default, so the default run is deterministic; when on, they are drawn
from a numpy Generator seeded by the configuration, in a fixed order per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadlink.common.frames import Readings, Vec3, WireState, rotate_to_body
from quadlink.common.schema import param

# ICAO standard atmosphere, troposphere (h < 11 km).
P0_HPA = 1013.25  # sea-level pressure
T0_K = 288.15  # sea-level temperature
LAPSE_K_M = 0.0065  # temperature lapse rate
ISA_EXPONENT = 5.25588  # g0 M / (R L)


def isa_pressure_hpa(alt_m: float) -> float:
    """Static pressure [hPa] at altitude alt_m AMSL: p0 (1 - L h / T0)^(g0 M / (R L)).

    The troposphere's formula; clamped where its base would reach zero (44 km), so a runaway
    climb reads a tiny pressure instead of a complex number.
    """
    return P0_HPA * max(1e-9, 1.0 - LAPSE_K_M * alt_m / T0_K) ** ISA_EXPONENT


def isa_temperature_c(alt_m: float) -> float:
    """Static temperature [degC] at altitude alt_m AMSL."""
    return T0_K - LAPSE_K_M * alt_m - 273.15


def isa_altitude_m(p_hpa: float) -> float:
    """Inverse of isa_pressure_hpa: pressure altitude [m]."""
    return T0_K / LAPSE_K_M * (1.0 - (p_hpa / P0_HPA) ** (1.0 / ISA_EXPONENT))


def magnetometer(field_ned_gauss: Vec3, roll: float, pitch: float, yaw: float) -> Vec3:
    """The Earth's field [gauss] in body FRD axes."""
    return rotate_to_body(field_ned_gauss, roll, pitch, yaw)


@dataclass(frozen=True, slots=True)
class SensorNoise:
    """[sensor_noise]: white noise (standard deviations) and constant biases; all 0 = off."""

    accel_std: float = param(0.0, "m/s^2", lo=0.0)
    gyro_std: float = param(0.0, "rad/s", lo=0.0)
    mag_std: float = param(0.0, "gauss", lo=0.0)
    baro_std: float = param(0.0, "hPa", lo=0.0)
    gps_pos_std: float = param(0.0, "m", lo=0.0)
    gps_vel_std: float = param(0.0, "m/s", lo=0.0)
    accel_bias: tuple[float, float, float] = param((0.0, 0.0, 0.0), "m/s^2")
    gyro_bias: tuple[float, float, float] = param((0.0, 0.0, 0.0), "rad/s")
    mag_bias: tuple[float, float, float] = param((0.0, 0.0, 0.0), "gauss")  # hard iron, FRD
    seed: int = param(0, lo=0)

    @property
    def off(self) -> bool:
        """No noise and no bias: the sensors read the truth."""
        return not any((self.accel_std, self.gyro_std, self.mag_std, self.baro_std,
                        self.gps_pos_std, self.gps_vel_std, *self.accel_bias,
                        *self.gyro_bias, *self.mag_bias))  # fmt: skip


def noisy(v: Vec3, std: float, bias: Vec3, rng: np.random.Generator | None) -> Vec3:
    """v + bias + N(0, std^2) per axis (v itself when rng is None or std and bias are 0)."""
    if rng is None or (std == 0.0 and bias == (0.0, 0.0, 0.0)):
        return v
    n = rng.standard_normal(3) * std if std > 0.0 else (0.0, 0.0, 0.0)
    return (v[0] + bias[0] + float(n[0]), v[1] + bias[1] + float(n[1]),
            v[2] + bias[2] + float(n[2]))  # fmt: skip


def true_readings(w: WireState, field_ned_gauss: Vec3, home_alt_m: float) -> Readings:
    """What perfect sensors read of the true state w (sitl.period compiles this)."""
    alt = home_alt_m - w.p_ned[2]
    e = w.euler_frd_ned
    return Readings(w.specific_force_frd, w.omega_frd,
                    magnetometer(field_ned_gauss, e[0], e[1], e[2]), isa_pressure_hpa(alt), alt,
                    isa_temperature_c(alt))  # fmt: skip


def with_noise(r: Readings, n: SensorNoise, rng: np.random.Generator | None) -> Readings:
    """r with n's noise and bias drawn from rng (in a fixed order: accel, gyro, mag, baro); r
    itself without rng."""
    if rng is None:
        return r
    baro = r.abs_pressure_hpa
    f = noisy(r.specific_force_frd, n.accel_std, n.accel_bias, rng)
    o = noisy(r.omega_frd, n.gyro_std, n.gyro_bias, rng)
    mag = noisy(r.mag_frd_gauss, n.mag_std, n.mag_bias, rng)
    if n.baro_std > 0.0:
        baro += float(rng.standard_normal()) * n.baro_std
    return Readings(f, o, mag, baro, r.pressure_alt_m, r.temperature_c)


def imu_readings(w: WireState, field_ned_gauss: Vec3, home_alt_m: float, n: SensorNoise,
                 rng: np.random.Generator | None) -> Readings:  # fmt: skip
    """The sensors' readings of the true state w, with n's noise and bias drawn from rng when
    rng is given."""
    return with_noise(true_readings(w, field_ned_gauss, home_alt_m), n, rng)


def gps_reading(w: WireState, n: SensorNoise, rng: np.random.Generator | None
                ) -> tuple[Vec3, Vec3]:  # fmt: skip
    """(position, velocity) in NED as a GPS receiver reports them: the truth plus n's noise."""
    return (noisy(w.p_ned, n.gps_pos_std, (0.0, 0.0, 0.0), rng),
            noisy(w.v_ned, n.gps_vel_std, (0.0, 0.0, 0.0), rng))  # fmt: skip
