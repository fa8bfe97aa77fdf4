"""The in-process closed loop: plant (sitl) and controller in one process, no I/O. Pure.

Deterministic: the same configuration gives the same trajectory, bit for bit. Time is counted in
integer microseconds; the controller runs every control period on the state sampled at its start
and its rotor commands are held over the period's physics steps (zero-order hold).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadlink.common.noise import noisy
from quadlink.common.schema import ConfigError
from quadlink.controller.config import ControllerSettings
from quadlink.controller.flight import (
    CONTROLLERS,
    HybridLaws,
    Plugin,
    guarded_step,
    make_laws,
)
from quadlink.controller.references import Trajectory
from quadlink.sitl.disturbances import Disturbance, make_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.mixing import AIRFRAMES, inputs_from_rotor_speeds
from quadlink.sitl.plant import plant_advance

__all__ = ["COLUMNS", "CONTROLLERS", "Run", "columns", "simulate"]

# Columns of Run.log, one row per control period (state at its start, what was applied over it):
# HEAD, the law's internals by name (the hybrid laws': sigma1..3, xi1, xi2), then TAIL.
HEAD = (
    "t", "x", "y", "z", "phi", "theta", "psi", "x_dot", "y_dot", "z_dot",
    "phi_dot", "theta_dot", "psi_dot",
    "x_d", "y_d", "z_d", "psi_d", "phi_d", "theta_d",
    "U1", "U2", "U3", "U4", "U1_cmd", "U2_cmd", "U3_cmd", "U4_cmd",
    "w1", "w2", "w3", "w4",
)  # fmt: skip
TAIL = ("d1", "d2", "d3", "thrust_scale", "rp_scale", "yaw_scale")


def columns(internals: tuple[str, ...]) -> tuple[str, ...]:
    """Run.log's columns for a law with these internals."""
    return (*HEAD, *internals, *TAIL)


COLUMNS = columns(HybridLaws.internals)  # the paper's laws'


@dataclass(frozen=True)
class Run:
    """A simulated flight: the log (one row per control period) and how it was made."""

    scenario: str
    controller: str
    disturbance: str
    trajectory: Trajectory
    dt: float
    log: np.ndarray  # shape (N, len(columns))
    t_disturbance: tuple[float, float] | None  # window in which a disturbance acts, if any
    columns: tuple[str, ...] = COLUMNS
    # When the law failed and why (flight.LawFailure, or what it raised); the built-in
    # VEHICLE_LAWS flew the rest.
    failure: tuple[float, str] | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.log[:, self.columns.index(name)]


def simulate(
    cfg: ControllerSettings,
    scenario: str,
    controller: str = "hybrid",
    disturbance: str | None = None,
    duration_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    trajectory: Trajectory | None = None,
    plugin: Plugin | None = None,
    d: Disturbance | None = None,
    noise: tuple[tuple[float, ...], int] | None = None,
) -> Run:
    """Fly `scenario` with `controller` ("hybrid", "hybrid-bl": boundary layer, "pid",
    "geometric", or plugin's name: controller.plugins.load_plugin). A plug-in that fails
    (flight.guarded_step) hands over to the built-in flight.VEHICLE_LAWS, which flies the rest
    (Run.failure).

    `trajectory` replaces the scenario's reference (the scenario still gives the initial state
    and, without duration_s, the duration), for example a `controller.references.waypoints`.
    `d` replaces the disturbance `disturbance` names (which then only labels the run);
    noise = (sigma (12), seed) offsets the state the law sees by common.noise.noisy, as
    quadlink.batch does (quadlink sweep's replay of one seed).
    """
    traj, initial, t_end = cfg.scenario(scenario)
    if trajectory is not None:
        traj = trajectory
    if duration_s is not None:
        if not (duration_s > 0.0 and duration_s < float("inf")):
            raise ConfigError(f"duration = {duration_s} s: must be > 0")
        t_end = duration_s
    kind = cfg.disturbance.kind if disturbance is None else disturbance
    p, p_ctrl, rotors = cfg.plant, cfg.nominal, cfg.rotor
    if d is None:
        d = make_disturbance(cfg.disturbance, p, kind)
    gains = cfg.gains

    h_us = cfg.sim.physics_dt_us
    n_sub = cfg.sim.substeps
    dt_us = cfg.sim.control_dt_us
    dt = dt_us * 1e-6
    af = AIRFRAMES[rotors.airframe]
    n_steps = round(t_end * 1e6 / dt_us)

    s = State(x=initial[0], y=initial[1], z=initial[2], psi=initial[3])
    w = (0.0, 0.0, 0.0, 0.0)
    try:
        laws = make_laws(controller, p_ctrl, gains, cfg.pid, rotors, plugin, cfg.geometric)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    c = None  # engaged at the first period
    cols = columns(laws.internals)
    gone = (float("nan"),) * len(laws.internals)  # its internals once another law flies
    failure = None
    rows = []
    every = max(1, n_steps // 100)
    for k in range(n_steps):
        t_us = k * dt_us
        t = t_us * 1e-6
        ref = traj.r(t)
        seen = s if noise is None else noisy(s, noise[0], noise[1], k)
        out, c, laws, failed = guarded_step(laws, seen, ref, c, dt)
        if failed is not None:
            failure = (t, failed)
        a = out.allocation
        w_cmd = a.w
        s0 = s
        s, w = plant_advance(s, w, w_cmd, t_us, h_us, n_sub, p, rotors, d)
        U = inputs_from_rotor_speeds(w_cmd, p, af)
        rows.append((
            t, *s0, ref.x[0], ref.y[0], ref.z[0], ref.psi[0], *out.attitude_d[:2],
            *U, *out.U_asked, *w_cmd, *(out.internals if failure is None else gone), *d(t),
            a.thrust_scale, a.rp_scale, a.yaw_scale,
        ))  # fmt: skip
        if progress is not None and k % every == 0:
            progress(t)
    window = None
    if kind == "table3":
        window = (cfg.disturbance.t_on, cfg.disturbance.t_off)
    elif kind != "none":
        window = (0.0, t_end)
    return Run(scenario, controller, kind, traj, dt, np.array(rows), window, cols, failure)
