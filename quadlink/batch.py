"""Batch simulation: quadlink.simulate's closed loop for N vehicles at once, compiled by numba,
the vehicles in parallel on every core. Pure.

Nothing here is new physics or a new law. Each vehicle runs, period by period, what
quadlink.simulate runs: the built-in law's step (controller.laws' hybrid_filtered, controller.pid,
controller.geometric), the allocation (controller.allocation), and plant.plant_advance's physics
(Eq. 2, Eq. 1 by RK4, motor lag, ground contact), each the same Python function compiled
(quadlink.common.compiled), without fast-math, in the same order. So a vehicle's trajectory is
simulate's bit for bit (tests/test_batch.py, each law). What differs is only where the numbers
live: states (N, 12), each vehicle's plant and nominal model (N, 16: Table 1), gains (N, G),
disturbances as arrays, and the reference sampled once for all (n_periods, 18).

Per vehicle, beside simulate's one configuration: Table 1 of the plant and of the controller's
model, the motor lag tau, the law's gains, a Table 3-like window (d, t_on, t_off) added to a
sampled disturbance (a random or Dryden process's samples, linearly interpolated as
sitl.disturbances.GaussMarkov does, through the wind's drag for Dryden), and white sensor noise
on the state the law sees (sigma; counter-based, so a vehicle's noise depends only on its
seed, never on which thread or worker flew it: quadlink.common.noise).

Why compiled and parallel: the research bench (quadlink tune, quadlink sweep) flies thousands of
vehicles; simulate flies one at about 3 x 10^4 physics steps per second (bench/bench_batch.py).
Without numba the same code runs in Python, slowly.
"""

from __future__ import annotations

import functools
from collections import namedtuple
from collections.abc import Callable
from dataclasses import astuple, fields, replace
from math import cos, exp, floor, radians, sin
from typing import NamedTuple

import numpy as np

from quadlink.common import compiled, noise
from quadlink.controller import allocation, geometric, laws, pid
from quadlink.controller.config import ControllerSettings
from quadlink.controller.kernel import T2, gains_array, table2_of
from quadlink.controller.params import GeometricGains, PidGains, Table2
from quadlink.controller.references import Trajectory
from quadlink.sitl import mixing, plant
from quadlink.sitl.disturbances import DisturbanceConfig, GaussMarkov, dryden_gusts, shaping_filter
from quadlink.sitl.dynamics import eq1_rhs
from quadlink.sitl.kernel import airframe_array, airframe_of, as_array, table1_of
from quadlink.sitl.params import Rotors, Table1

prange = compiled.numba.prange if compiled.JIT else range  # type: ignore[union-attr]

LAW_CODES = {"hybrid": 0, "hybrid-bl": 0, "pid": 1, "geometric": 2}
STATE_LEN = 9  # a law's state per vehicle: HybridState (9), PidState (3), none
# One row per control period, as simulate's Run.log has them: the state at the period's start,
# U1..U4 delivered (Eq. 2 of the rotor commands, the plant's kt, kb) and the allocation's scales.
LOG_COLUMNS = ("x", "y", "z", "phi", "theta", "psi", "x_dot", "y_dot", "z_dot", "phi_dot",
               "theta_dot", "psi_dot", "U1", "U2", "U3", "U4", "thrust_scale", "rp_scale",
               "yaw_scale")  # fmt: skip
# The gain tables as namedtuples: the attribute access the laws do compiles on them.
PidTuple = namedtuple("PidTuple", [f.name for f in fields(PidGains)])  # type: ignore[misc]
GeoTuple = namedtuple("GeoTuple", [f.name for f in fields(GeometricGains)])  # type: ignore[misc]


# ---------------------------------------------------------------- the disturbance of a vehicle
def disturbance_at(t: float, dw: np.ndarray, ds: np.ndarray, d_dt: float, wind: np.ndarray
                   ) -> tuple[float, float, float]:  # fmt: skip
    """d(t) [m/s^2]: the window dw = (d1, d2, d3, t_on, t_off) plus the samples ds (S, 3),
    interpolated as GaussMarkov does and, where wind[0] = 1, taken as gusts (u, v, w) through
    sitl.disturbances.wind_disturbance with wind = (1, V, cos, sin, k1/m, k2/m, k3/m)."""
    a0 = a1 = a2 = 0.0
    if dw[3] < t < dw[4]:
        a0, a1, a2 = dw[0], dw[1], dw[2]
    if ds.shape[0] == 0:
        return a0, a1, a2
    u = max(t, 0.0) / d_dt
    k = floor(u)
    f = u - k
    g0 = ds[k, 0] + f * (ds[k + 1, 0] - ds[k, 0])
    g1 = ds[k, 1] + f * (ds[k + 1, 1] - ds[k, 1])
    g2 = ds[k, 2] + f * (ds[k + 1, 2] - ds[k, 2])
    if wind[0] == 1.0:
        V, c, s = wind[1], wind[2], wind[3]
        g0, g1, g2 = (wind[4] * ((V + g0) * c - g1 * s), wind[5] * ((V + g0) * s + g1 * c),
                      wind[6] * g2)  # fmt: skip
    return a0 + g0, a1 + g1, a2 + g2


# ---------------------------------------------------------------- the plant of a vehicle
def _stage(y: tuple, c: float, k: tuple) -> tuple:
    """y + c k, element by element (RK4's stage argument, as sitl.integrate forms it)."""
    return (y[0] + c * k[0], y[1] + c * k[1], y[2] + c * k[2], y[3] + c * k[3],
            y[4] + c * k[4], y[5] + c * k[5], y[6] + c * k[6], y[7] + c * k[7],
            y[8] + c * k[8], y[9] + c * k[9], y[10] + c * k[10], y[11] + c * k[11])  # fmt: skip


def _rk4(y: tuple, U: tuple, w_r: float, t: float, h: float, p: tuple, dw: np.ndarray,
         ds: np.ndarray, d_dt: float, wind: np.ndarray) -> tuple:  # fmt: skip
    """sitl.integrate.rk4_step of Eq. 1 with the inputs held: the same tableau, the same
    order of operations."""
    h2 = 0.5 * h
    U1, U2, U3, U4 = U
    k1 = eq1_rhs(y, U1, U2, U3, U4, w_r, disturbance_at(t, dw, ds, d_dt, wind), p)
    dm = disturbance_at(t + h2, dw, ds, d_dt, wind)
    k2 = eq1_rhs(_stage(y, h2, k1), U1, U2, U3, U4, w_r, dm, p)
    k3 = eq1_rhs(_stage(y, h2, k2), U1, U2, U3, U4, w_r, dm, p)
    k4 = eq1_rhs(_stage(y, h, k3), U1, U2, U3, U4, w_r, disturbance_at(t + h, dw, ds, d_dt,
                                                                      wind), p)  # fmt: skip
    h6 = h / 6.0
    return (y[0] + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            y[1] + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            y[2] + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
            y[3] + h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
            y[4] + h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
            y[5] + h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
            y[6] + h6 * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
            y[7] + h6 * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
            y[8] + h6 * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8]),
            y[9] + h6 * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9]),
            y[10] + h6 * (k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10]),
            y[11] + h6 * (k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11]))  # fmt: skip


def _steps(s: tuple, w: tuple, t: float, h: float, n: int, p: tuple, ground: bool, af: tuple,
           dw: np.ndarray, ds: np.ndarray, d_dt: float, wind: np.ndarray) -> tuple:  # fmt: skip
    """plant._steps: n RK4 steps with w held, the ground's contact as it decides it."""
    U = mixing.inputs_from_rotor_speeds(w, p, af)
    w_r = mixing.w_r_of(w, af)
    if not (ground and s[2] <= 0.0):
        y = s
        aloft = True
        for j in range(n):
            y = _rk4(y, U, w_r, t + j * h, h, p, dw, ds, d_dt, wind)
            if ground and (y[2] < 0.0 if j == n - 1 else not y[2] > 0.0):
                aloft = False  # plant.stays_aloft's test, step by step
        if aloft:
            return y
    for j in range(n):
        tj = t + j * h
        d3 = disturbance_at(tj, dw, ds, d_dt, wind)[2] if ground and s[2] <= 0.0 else 0.0
        if ground and s[2] <= 0.0 and plant.rests(s, U[0], d3, p):
            s = plant.stopped(s)
            continue
        s = _rk4(s, U, w_r, tj, h, p, dw, ds, d_dt, wind)
        if ground and s[2] < 0.0:
            s = plant.stopped(s)
    return s


def advance(s: tuple, w: tuple, w_cmd: tuple, t_us: int, h_us: int, n: int, p: tuple,
            tau: float, lo: float, hi: float, ground: bool, af: tuple, dw: np.ndarray,
            ds: np.ndarray, d_dt: float, wind: np.ndarray) -> tuple[tuple, tuple]:  # fmt: skip
    """plant.plant_advance: (state, rotor speeds) after n steps of h_us from t_us."""
    h = h_us * 1e-6
    c = plant.clip4(w_cmd, lo, hi)
    if tau <= 0.0:
        return _steps(s, c, t_us * 1e-6, h, n, p, ground, af, dw, ds, d_dt, wind), c
    a_mid, a = exp(-(0.5 * h) / tau), exp(-h / tau)
    for j in range(n):
        w_mid = plant.lag4(w, c, a_mid)
        s = _steps(s, w_mid, (t_us + j * h_us) * 1e-6, h, 1, p, ground, af, dw, ds, d_dt, wind)
        w = plant.lag4(w, c, a)
    return s, w


# ---------------------------------------------------------------- the law of a vehicle
def law_step(law: int, s: tuple, ref: laws.Ref, c: np.ndarray, first: bool, dt: float,
             p: tuple, g: np.ndarray, af: tuple, lo2: float, hi2: float
             ) -> tuple[tuple, allocation.Allocation]:  # fmt: skip
    """One period of built-in law `law` (LAW_CODES) on state s: (U asked, allocation); c, the
    law's state, is updated in place (engaged first when `first`)."""
    if law == 0:
        k = table2_of(g[:T2])
        if first:
            c0 = laws.hybrid_init(s, ref, p, k)
            c[0], c[1], c[8] = c0.xi1, c0.xi2, c0.w_r
            c[2], c[3], c[4] = c0.f_phi
            c[5], c[6], c[7] = c0.f_theta
        f = g[T2 : T2 + 12]
        F = ((f[0], f[1], f[2]), (f[3], f[4], f[5]), (f[6], f[7], f[8])), (f[9], f[10], f[11])
        hs = laws.HybridState(c[0], c[1], (c[2], c[3], c[4]), (c[5], c[6], c[7]), c[8])
        out, nx = laws.hybrid_filtered(s, ref, hs, dt, p, k, F)
        U = (out.U1, out.U2, out.U3, out.U4)
        a = allocation.allocate_squared(out.U1, out.U2, out.U3, out.U4, p, af, lo2, hi2)
        c[0], c[1] = nx.xi1, nx.xi2
        c[2], c[3], c[4] = nx.f_phi
        c[5], c[6], c[7] = nx.f_theta
        c[8] = mixing.w_r_of(a.w, af)
        return U, a
    if law == 1:
        k1 = PidTuple(g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8], g[9], g[10], g[11],
                      g[12], g[13], g[14], g[15])  # fmt: skip
        if first:
            c[0] = c[1] = c[2] = 0.0
        po, pn = pid.pid_step(s, ref, pid.PidState(c[0], c[1], c[2]), dt, p, k1)
        c[0], c[1], c[2] = pn.ix, pn.iy, pn.iz
        U = (po.U1, po.U2, po.U3, po.U4)
    else:
        k2 = GeoTuple(g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8], g[9], g[10])
        go = geometric.geometric_step(s, ref, p, k2)
        U = (go.U1, go.U2, go.U3, go.U4)
    return U, allocation.allocate_squared(U[0], U[1], U[2], U[3], p, af, lo2, hi2)


# ---------------------------------------------------------------- N vehicles
def fly(law: int, X: np.ndarray, P: np.ndarray, Pn: np.ndarray, tau: np.ndarray, G: np.ndarray,
        refs: np.ndarray, DW: np.ndarray, DS: np.ndarray, d_dt: float, WIND: np.ndarray,
        sigma: np.ndarray, seeds: np.ndarray, rotor: np.ndarray, dt_us: int, h_us: int,
        n_sub: int, log: np.ndarray) -> np.ndarray:  # fmt: skip
    """Every vehicle i from X[i] over len(refs) control periods (module docstring); X is
    updated in place to the final states, log[i, k] (when log has rows) gets period k's row
    (LOG_COLUMNS). Returns each vehicle's rotor speeds at the end (N, 4)."""
    N = X.shape[0]
    W_end = np.zeros((N, 4))
    logged = log.shape[0] > 0
    for i in prange(N):
        fly_one(law, X[i], P[i], Pn[i], tau[i], G[i], refs, DW[i], DS[i], d_dt, WIND[i],
                sigma[i], seeds[i], rotor, dt_us, h_us, n_sub, log[i] if logged else log[0:0, 0],
                W_end[i])  # fmt: skip
    return W_end


def fly_one(law: int, x: np.ndarray, pa: np.ndarray, pna: np.ndarray, tau: float,
            g: np.ndarray, refs: np.ndarray, dw: np.ndarray, ds: np.ndarray, d_dt: float,
            wind: np.ndarray, sigma: np.ndarray, seed: int, rotor: np.ndarray, dt_us: int,
            h_us: int, n_sub: int, log: np.ndarray, w_end: np.ndarray) -> None:  # fmt: skip
    """One vehicle of fly: x (12) in place, log (T, len(LOG_COLUMNS)) or empty, w_end (4)."""
    lo, hi, ground = rotor[0], rotor[1], rotor[2] == 1.0
    af = airframe_of(rotor[3:15])
    dt = dt_us * 1e-6
    p, pn = table1_of(pa), table1_of(pna)
    c = np.zeros(STATE_LEN)
    s = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11])
    w = (0.0, 0.0, 0.0, 0.0)
    for k in range(refs.shape[0]):
        r = refs[k]
        ref = laws.Ref((r[0], r[1], r[2], r[3], r[4]), (r[5], r[6], r[7], r[8], r[9]),
                       (r[10], r[11], r[12], r[13], r[14]), (r[15], r[16], r[17]))  # fmt: skip
        seen = s
        if sigma[12] > 0.0:  # sensor noise on what the law sees
            n = [s[j] + sigma[j] * noise.gauss(seed, k, j) for j in range(12)]
            seen = (n[0], n[1], n[2], n[3], n[4], n[5], n[6], n[7], n[8], n[9], n[10], n[11])
        U, a = law_step(law, seen, ref, c, k == 0, dt, pn, g, af, lo * lo, hi * hi)
        if log.shape[0] > 0:
            row = log[k]
            for j in range(12):
                row[j] = s[j]
            row[12], row[13], row[14], row[15] = mixing.inputs_from_rotor_speeds(a.w, p, af)
            row[16], row[17], row[18] = a.thrust_scale, a.rp_scale, a.yaw_scale
        s, w = advance(s, w, a.w, k * dt_us, h_us, n_sub, p, tau, lo, hi, ground, af, dw, ds,
                       d_dt, wind)  # fmt: skip
    for j in range(12):
        x[j] = s[j]
    for j in range(4):
        w_end[j] = w[j]


@functools.cache
def kernel() -> Callable | None:
    """fly compiled (None without numba), made at the first use: a process that only imports
    this module (every quadlink command does, through the CLI's parser) makes no numba
    dispatcher and so writes nothing into numba's cache (the image's are read-only)."""
    return compiled.njit(
        fly,
        fly_one, disturbance_at, _stage, _rk4, _steps, advance, table2_of, law_step,
        noise.gauss, noise._h32,
        eq1_rhs, table1_of, airframe_of, plant.clip4, plant.lag4, plant.rests, plant.stopped,
        plant.on_ground,
        mixing.inputs_from_rotor_speeds, mixing.w_r_of, mixing.split_inverse, mixing._norm2,
        allocation.allocate_squared, allocation._max_scale,
        laws.hybrid_init, laws.hybrid_filtered, laws.switch, laws.altitude_law, laws.thrust,
        laws.position_law, laws.limit_tilt, laws.limit_thrust, laws.attitude_from_acceleration,
        laws._add, laws._atan2,
        laws.attitude_feedforward, laws._feedforward, laws.filter_apply, laws.wrap_pi,
        laws.attitude_laws, pid.pid_step, pid.pid_attitude, pid._clamp,
        geometric.geometric_step, geometric.attitude_law, geometric.reference_rates,
        geometric.unit_jet, geometric._cross_jet, geometric.frame_of, geometric._vee_of,
        geometric.rotation, geometric.body_rates, geometric.euler_accelerations,
        geometric.moments_of, geometric._add, geometric._sub, geometric._mul, geometric._dot,
        geometric._cross,
        parallel=True,
    )  # fmt: skip


# ---------------------------------------------------------------- the arrays of the Python side
def reference_table(traj: Trajectory, n: int, dt_us: int) -> np.ndarray:
    """traj at the start of each of n control periods, as simulate samples it (t = k dt_us
    [us] * 1e-6): rows (x jet, y jet, z jet: 5 each; psi: 3)."""
    out = np.empty((n, 18))
    for k in range(n):
        r = traj.r(k * dt_us * 1e-6)
        out[k] = (*r.x, *r.y, *r.z, *r.psi)
    return out


def gains_row(law: str, gains: Table2, pid_gains: PidGains, geo: GeometricGains, dt: float
              ) -> np.ndarray:  # fmt: skip
    """The law's gains as fly's G row: Table 2 and the command filter's (Ad, Bd) for the
    hybrid laws (switching "sat" for hybrid-bl), PidGains, or GeometricGains."""
    if law in ("hybrid", "hybrid-bl"):
        k = gains if law == "hybrid" else replace(gains, switching="sat")
        (a, b, c), B = laws.command_filter(k.attitude_filter_wn, dt)
        return np.array([*gains_array(k), *a, *b, *c, *B])
    return np.array(astuple(pid_gains if law == "pid" else geo), dtype=np.float64)


def rotor_row(r: Rotors) -> np.ndarray:
    """fly's rotor: omega_min, omega_max, ground, the airframe's rows (12)."""
    return np.array([r.omega_min, r.omega_max, float(r.ground),
                     *airframe_array(mixing.AIRFRAMES[r.airframe])])  # fmt: skip


class Fleet(NamedTuple):
    """N vehicles' inputs to fly (its arguments, by name)."""

    law: str
    X: np.ndarray  # (N, 12) initial states
    P: np.ndarray  # (N, 16) the plant's Table 1
    Pn: np.ndarray  # (N, 16) the controller's nominal model
    tau: np.ndarray  # (N,) motor lag [s]
    G: np.ndarray  # (N, G) the law's gains (gains_row)
    DW: np.ndarray  # (N, 5) window d1, d2, d3 [m/s^2], t_on, t_off [s]
    DS: np.ndarray  # (N, S, 3) sampled disturbance or gusts; S = 0: none
    d_dt: float  # s, the samples' spacing
    WIND: np.ndarray  # (N, 7) disturbance_at's wind
    sigma: np.ndarray  # (N, 13) sensor noise std on each state (12), then 1.0 if any
    seeds: np.ndarray  # (N,) int64 the noise's seed per vehicle


def uniform(law: str, n: int, x0: tuple[float, ...], p: Table1, pn: Table1, tau: float,
            g: np.ndarray) -> Fleet:  # fmt: skip
    """n identical vehicles without disturbance or noise (fields to replace as needed)."""
    return Fleet(law, np.tile(np.asarray(x0, float), (n, 1)), np.tile(as_array(p), (n, 1)),
                 np.tile(as_array(pn), (n, 1)), np.full(n, tau), np.tile(g, (n, 1)),
                 np.zeros((n, 5)), np.zeros((n, 0, 3)), 1.0, np.zeros((n, 7)), np.zeros((n, 13)),
                 np.zeros(n, dtype=np.int64))  # fmt: skip


def repeated(f: Fleet, n: int) -> Fleet:
    """A one-vehicle fleet f as n copies of its vehicle."""
    return f._replace(**{k: np.repeat(v, n, axis=0) for k, v in f._asdict().items()
                         if isinstance(v, np.ndarray)})  # fmt: skip


def disturbance_arrays(d: DisturbanceConfig, p: Table1, kind: str, t_end: float
                       ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:  # fmt: skip
    """(window (5), samples (S, 3), their spacing, wind (7)) of sitl.disturbances'
    make_disturbance(d, p, kind) over [0, t_end]: the same numbers (the random kinds' samples
    drawn by its own GaussMarkov). Kinds none, table3, random, dryden; ValueError otherwise."""
    none = np.zeros((0, 3))
    if kind == "none":
        return np.zeros(5), none, 1.0, np.zeros(7)
    if kind == "table3":
        return np.array([*d.table3_d, d.t_on, d.t_off]), none, 1.0, np.zeros(7)
    if kind not in ("random", "dryden"):
        raise ValueError(f"batch: disturbance {kind!r} is not one of none, table3, random, dryden")
    dt = 1.0 / d.sample_rate_hz
    rng = np.random.default_rng(d.seed)
    if kind == "random":
        gm = GaussMarkov([shaping_filter([1.0], [d.random_tau_s, 1.0], s, dt)
                          for s in d.random_sigma], dt, rng)  # fmt: skip
        wind = np.zeros(7)
    else:
        gm = dryden_gusts(d.dryden_w20_m_s, d.dryden_altitude_m, d.mean_wind_m_s, dt, rng)
        a = radians(d.wind_dir_deg)
        wind = np.array([1.0, d.mean_wind_m_s, cos(a), sin(a), p.k1 / p.m, p.k2 / p.m,
                         p.k3 / p.m])  # fmt: skip
    n = floor(t_end / dt) + 2  # GaussMarkov reads samples k and k + 1 at t <= t_end
    gm(t_end)
    return np.zeros(5), np.array(gm.samples[:n]), dt, wind


def configured(cfg: ControllerSettings, scenario: str, law: str, kind: str | None = None,
               n: int = 1) -> tuple[Fleet, np.ndarray]:  # fmt: skip
    """n vehicles flying what simulate(cfg, scenario, law, kind) flies, and the reference."""
    traj, init, t_end = cfg.scenario(scenario)
    dt_us = cfg.sim.control_dt_us
    refs = reference_table(traj, round(t_end * 1e6 / dt_us), dt_us)
    g = gains_row(law, cfg.gains, cfg.pid, cfg.geometric, dt_us * 1e-6)
    x0 = (init[0], init[1], init[2], 0.0, 0.0, init[3], *(0.0,) * 6)
    fl = uniform(law, n, x0, cfg.plant, cfg.nominal, cfg.rotor.tau, g)
    kind = cfg.disturbance.kind if kind is None else kind
    dw, ds, d_dt, wind = disturbance_arrays(cfg.disturbance, cfg.plant, kind, t_end)
    fl = fl._replace(DW=np.tile(dw, (n, 1)), DS=np.tile(ds, (n, 1, 1)), d_dt=d_dt,
                     WIND=np.tile(wind, (n, 1)))  # fmt: skip
    return fl, refs


def run(fleet: Fleet, refs: np.ndarray, r: Rotors, dt_us: int, h_us: int, n_sub: int,
        logged: bool = False) -> tuple[np.ndarray, np.ndarray | None]:  # fmt: skip
    """Fly the fleet over refs: (final states (N, 12), log (N, T, len(LOG_COLUMNS)) or None)."""
    X = np.ascontiguousarray(fleet.X, dtype=np.float64).copy()
    N, T = X.shape[0], refs.shape[0]
    log = np.zeros((N, T, len(LOG_COLUMNS)) if logged else (0, 0, len(LOG_COLUMNS)))
    fn = kernel() or fly
    f = fleet
    fn(LAW_CODES[f.law], X, f.P, f.Pn, f.tau, f.G, refs, f.DW, f.DS, f.d_dt, f.WIND, f.sigma,
       f.seeds, rotor_row(r), dt_us, h_us, n_sub, log)  # fmt: skip
    return X, (log if logged else None)


def warm() -> str:
    """Compile the kernel now (or load it from numba's cache); says which runs."""
    if kernel() is not None:
        fl = uniform("pid", 1, (0.0,) * 12, Table1(), Table1(), 0.0,
                     gains_row("pid", Table2(), PidGains(), GeometricGains(), 0.004))  # fmt: skip
        run(fl, np.zeros((1, 18)), Rotors(), 4000, 1000, 4)
    return compiled.describe(kernel())
