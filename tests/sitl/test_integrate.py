"""RK4 has order 4, agrees with scipy's solve_ivp on the open-loop plant, and runs are
deterministic bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from quadlink.config import Config
from quadlink.simulate import simulate
from quadlink.sitl.disturbances import no_disturbance
from quadlink.sitl.dynamics import State, eq1_rhs
from quadlink.sitl.integrate import rk4_step
from quadlink.sitl.mixing import inputs_from_rotor_speeds, w_r_of
from quadlink.sitl.plant import plant_step


def test_rk4_converges_at_order_4():
    """y' = A y against expm(A t) y0; slope of log error against log h (diffrax's test)."""
    A = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 1.0], [0.0, -1.0, -0.2]])
    y0 = [1.0, 0.0, 0.5]
    exact = expm(A * 2.0) @ y0
    hs, errs = [0.1, 0.05, 0.025, 0.0125], []
    for h in hs:
        y = y0
        for k in range(round(2.0 / h)):
            y = rk4_step(lambda t, v: tuple(A @ np.asarray(v)), k * h, y, h)
        errs.append(np.linalg.norm(np.asarray(y) - exact))
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert order == pytest.approx(4.0, abs=0.3)


def test_rk4_agrees_with_solve_ivp_on_the_open_loop_plant(table1):
    """Unequal rotor speeds (roll, pitch, yaw torques and a gyroscopic term), 2 s, airborne."""
    w = (640.0, 610.0, 600.0, 650.0)
    U = inputs_from_rotor_speeds(w, table1)
    w_r = w_r_of(w)
    s0 = State(z=50.0, phi=0.05, theta=-0.03, phi_dot=0.2)
    s = s0
    for k in range(2000):
        s = plant_step(s, w, k * 1e-3, 1e-3, table1, no_disturbance, ground=False)
    ref = solve_ivp(
        lambda t, y: eq1_rhs(y, *U, w_r, (0.0, 0.0, 0.0), table1),
        (0.0, 2.0),
        list(s0),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
    )
    assert np.max(np.abs(np.asarray(s) - ref.y[:, -1])) < 1e-8


@pytest.mark.parametrize("controller", ["hybrid", "pid"])
def test_two_runs_are_identical_bit_for_bit(controller):
    cfg = Config()
    a = simulate(cfg, "spiral", controller, "dryden", duration_s=3.0)
    b = simulate(cfg, "spiral", controller, "dryden", duration_s=3.0)
    assert a.log.tobytes() == b.log.tobytes()
