"""Disturbance accelerations d(t) = (d1, d2, d3) [m/s^2] entering Eq. 1's x, y, z rows. Pure.

Kinds: none; Table 3's step windows; constant; harmonic; seeded random (first-order Gauss-Markov);
Dryden gusts. Each is a callable t [s] -> (d1, d2, d3), built once by `make_disturbance`.

Dryden gusts: the continuous forms of MIL-F-8785C (1980), section 3.7.2, with its low-altitude
scale lengths and intensities (h < 1000 ft, in feet): L_w = h, L_u = L_v = h / (0.177 +
0.000823 h)^1.2, sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, and
the spectra's shaping filters (tau = L / V)
    H_u(s) ~ 1 / (1 + tau_u s),    H_v(s), H_w(s) ~ (1 + sqrt(3) tau s) / (1 + tau s)^2,
each scaled so its output has variance sigma^2 (the MIL-F-8785C gains do exactly that). The
frozen-turbulence speed V is the mean wind (the vehicle hovers in it), the reference altitude h
is fixed so d depends on t alone. The wind acts through Eq. 1's translational drag: the drag on
the air-relative velocity, -k/m (v - W), is -k/m v + k/m W, so d = (k1 Wx, k2 Wy, k3 Wz) / m.

The random kinds are exact discretisations of linear Gaussian filters (Van Loan's method), drawn
from a seeded numpy Generator, started in their stationary distribution, sampled at
sample_rate_hz and linearly interpolated; samples are drawn in order as t advances, so the same
seed gives the same d(t) whatever the query pattern.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from math import cos, floor, pi, radians, sin, sqrt

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from quadlink.common.schema import ConfigError, param
from quadlink.sitl.params import Table1

D3 = tuple[float, float, float]
Disturbance = Callable[[float], D3]

KINDS = ("none", "table3", "constant", "harmonic", "random", "dryden")
FT = 0.3048  # m per ft


@dataclass(frozen=True, slots=True)
class DisturbanceConfig:
    """[disturbance] table: the kind and the parameters of every kind."""

    kind: str = param("none", choices=KINDS)
    table3_d: tuple[float, float, float] = param((2.0, 0.8, 3.0), "m/s^2")  # Table 3
    t_on: float = param(5.0, "s", lo=0.0)  # Table 3: 5 < t < 10
    t_off: float = param(10.0, "s", lo=0.0)
    constant_d: tuple[float, float, float] = param((0.0, 0.0, 0.0), "m/s^2")
    harmonic_amplitude: tuple[float, float, float] = param((1.0, 0.5, 0.5), "m/s^2")
    harmonic_frequency_hz: tuple[float, float, float] = param((0.2, 0.3, 0.1), "Hz", lo=0.0)
    harmonic_phase_rad: tuple[float, float, float] = param((0.0, 0.0, 0.0), "rad")
    random_sigma: tuple[float, float, float] = param((0.5, 0.5, 0.3), "m/s^2", lo=0.0)
    random_tau_s: float = param(1.0, "s", lo=0.0, lo_open=True)
    dryden_w20_m_s: float = param(7.7, "m/s", lo=0.0)  # 15 kt: MIL-F-8785C "light"
    dryden_altitude_m: float = param(10.0, "m", lo=0.0, lo_open=True, hi=304.8)
    mean_wind_m_s: float = param(5.0, "m/s", lo=0.0)
    wind_dir_deg: float = param(0.0, "deg")  # direction the wind blows toward, from +x, CCW
    sample_rate_hz: float = param(100.0, "Hz", lo=0.0, lo_open=True)
    seed: int = param(0, lo=0)

    def check(self, where: str) -> None:
        """Cross-field checks."""
        if self.t_off < self.t_on:
            raise ConfigError(f"{where}.t_off = {self.t_off} s: must not be before t_on")
        if self.kind == "dryden" and self.mean_wind_m_s <= 0.0:
            raise ConfigError(
                f"{where}.mean_wind_m_s must be > 0 for dryden (it is V in tau = L/V)"
            )


def no_disturbance(t: float) -> D3:
    """d = 0."""
    return (0.0, 0.0, 0.0)


def window(d: D3, t_on: float, t_off: float) -> Disturbance:
    """Table 3: d for t_on < t < t_off, zero elsewhere."""

    def d_of_t(t: float) -> D3:
        return d if t_on < t < t_off else (0.0, 0.0, 0.0)

    return d_of_t


def summed(a: Disturbance, b: Disturbance) -> Disturbance:
    """a(t) + b(t), component by component (a Table 3-like window in a gusty wind)."""

    def d_of_t(t: float) -> D3:
        x, y = a(t), b(t)
        return (x[0] + y[0], x[1] + y[1], x[2] + y[2])

    return d_of_t


def constant(d: D3) -> Disturbance:
    """d(t) = d."""
    return lambda t: d


def harmonic(amplitude: D3, frequency_hz: D3, phase_rad: D3) -> Disturbance:
    """d_i(t) = A_i sin(2 pi f_i t + phase_i)."""
    (a1, a2, a3), (f1, f2, f3), (p1, p2, p3) = amplitude, frequency_hz, phase_rad
    w1, w2, w3 = 2 * pi * f1, 2 * pi * f2, 2 * pi * f3
    return lambda t: (a1 * sin(w1 * t + p1), a2 * sin(w2 * t + p2), a3 * sin(w3 * t + p3))


def shaping_filter(
    num: list[float], den: list[float], sigma: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretisation of num(s)/den(s) driven by white noise, scaled to output std sigma.

    Returns (Ad, L, Cs, P): x_{k+1} = Ad x_k + L n_k with n_k ~ N(0, I), y_k = Cs x_k, and the
    stationary covariance P of x. Controllable canonical form; den monic after normalising.
    """
    den_a = np.asarray(den, float) / den[0]
    num_a = np.asarray(num, float) / den[0]
    n = len(den_a) - 1
    A = np.zeros((n, n))
    A[0, :] = -den_a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    c = np.zeros(n)
    c[n - len(num_a) :] = num_a
    # Van Loan (1978): expm([[-A, B B^T], [0, A^T]] dt) gives Ad and the noise covariance Qd.
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
    E = expm(M * dt)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    P = solve_continuous_lyapunov(A, -B @ B.T)
    scale = sigma / sqrt(float(c @ P @ c)) if sigma > 0.0 else 0.0
    L = np.linalg.cholesky(Qd + 1e-300 * np.eye(n))
    return Ad, L, c * scale, P


class GaussMarkov:
    """Independent scalar linear Gaussian processes sampled at dt, interpolated linearly."""

    BLOCK = 1024

    def __init__(
        self,
        filters: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
        dt: float,
        rng: np.random.Generator,
    ) -> None:
        self.filters, self.dt, self.rng = filters, dt, rng
        self.x = [rng.multivariate_normal(np.zeros(len(P)), P) for _, _, _, P in filters]
        self.samples: list[tuple[float, ...]] = []

    def _extend(self) -> None:
        cols = []
        for i, (Ad, L, c, _) in enumerate(self.filters):
            x, ys = self.x[i], np.empty(self.BLOCK)
            noise = self.rng.standard_normal((self.BLOCK, len(x)))
            for k in range(self.BLOCK):
                ys[k] = c @ x
                x = Ad @ x + L @ noise[k]
            self.x[i] = x
            cols.append(ys)
        self.samples.extend(zip(*(col.tolist() for col in cols), strict=True))

    def __call__(self, t: float) -> tuple[float, ...]:
        u = max(t, 0.0) / self.dt
        k = floor(u)
        while k + 1 >= len(self.samples):
            self._extend()
        a, b, f = self.samples[k], self.samples[k + 1], u - k
        return tuple(ai + f * (bi - ai) for ai, bi in zip(a, b, strict=True))


def dryden_gusts(
    w20: float, altitude: float, V: float, dt: float, rng: np.random.Generator
) -> GaussMarkov:
    """MIL-F-8785C low-altitude Dryden gust velocities (u, v, w) [m/s]; see module docstring."""
    h_ft = altitude / FT
    denom = 0.177 + 0.000823 * h_ft
    L_w = h_ft * FT
    L_u = L_v = h_ft / denom**1.2 * FT
    sigma_w = 0.1 * w20
    sigma_u = sigma_v = sigma_w / denom**0.4
    tau_u, tau_v, tau_w = L_u / V, L_v / V, L_w / V
    return GaussMarkov(
        [
            shaping_filter([1.0], [tau_u, 1.0], sigma_u, dt),
            shaping_filter([sqrt(3) * tau_v, 1.0], [tau_v**2, 2 * tau_v, 1.0], sigma_v, dt),
            shaping_filter([sqrt(3) * tau_w, 1.0], [tau_w**2, 2 * tau_w, 1.0], sigma_w, dt),
        ],
        dt,
        rng,
    )


def wind_disturbance(
    gusts: Callable[[float], tuple[float, ...]], mean_wind: float, wind_dir: float, p: Table1
) -> Disturbance:
    """d = k W / m for the wind W = mean wind + gusts (u along, v across, w up)."""
    c, s = cos(wind_dir), sin(wind_dir)
    k1m, k2m, k3m = p.k1 / p.m, p.k2 / p.m, p.k3 / p.m

    def d_of_t(t: float) -> D3:
        u, v, w = gusts(t)
        Wx = (mean_wind + u) * c - v * s
        Wy = (mean_wind + u) * s + v * c
        return (k1m * Wx, k2m * Wy, k3m * w)

    return d_of_t


def make_disturbance(cfg: DisturbanceConfig, p: Table1, kind: str | None = None) -> Disturbance:
    """The d(t) of `kind` (default cfg.kind) with cfg's parameters, random kinds seeded."""
    kind = cfg.kind if kind is None else kind
    dt = 1.0 / cfg.sample_rate_hz
    if kind == "none":
        return no_disturbance
    if kind == "table3":
        return window(cfg.table3_d, cfg.t_on, cfg.t_off)
    if kind == "constant":
        return constant(cfg.constant_d)
    if kind == "harmonic":
        return harmonic(cfg.harmonic_amplitude, cfg.harmonic_frequency_hz, cfg.harmonic_phase_rad)
    if kind == "random":
        rng = np.random.default_rng(cfg.seed)
        tau = cfg.random_tau_s
        return GaussMarkov(
            [shaping_filter([1.0], [tau, 1.0], s, dt) for s in cfg.random_sigma], dt, rng
        )  # type: ignore[return-value]
    if kind == "dryden":
        if cfg.mean_wind_m_s <= 0.0:
            raise ConfigError("disturbance.mean_wind_m_s must be > 0 for dryden")
        rng = np.random.default_rng(cfg.seed)
        gusts = dryden_gusts(cfg.dryden_w20_m_s, cfg.dryden_altitude_m, cfg.mean_wind_m_s, dt, rng)
        return wind_disturbance(gusts, cfg.mean_wind_m_s, radians(cfg.wind_dir_deg), p)
    raise ConfigError(f"disturbance kind {kind!r}: must be one of {list(KINDS)}")
