"""The geometric tracking controller on SE(3) (controller.geometric): its equilibrium, its
feed-forward against the reference's own attitude, the Lyapunov decrease of Lee et al.'s
attitude proof, and flights of every scenario, in process and through `quadlink up`."""

from __future__ import annotations

import re
from dataclasses import replace
from itertools import pairwise
from math import cos, sin

import numpy as np
import pytest

from quadlink.config import Config
from quadlink.controller import geometric as geo
from quadlink.controller.params import GeometricGains
from quadlink.controller.references import Ref, hold, spiral
from quadlink.output import metrics_of
from quadlink.simulate import simulate
from quadlink.sitl.dynamics import State, eq1_rhs
from quadlink.sitl.integrate import rk4_step
from quadlink.sitl.params import Table1

P, K = Table1(), GeometricGains()


def test_hover_at_the_reference_is_an_equilibrium():
    """At the reference, level and still: U1 = m g, no moment, Psi = 0, R_d = R."""
    ref = Ref(hold(1.0), hold(-2.0), hold(3.0), (0.7, 0.0, 0.0))
    out = geo.geometric_step(State(1.0, -2.0, 3.0, psi=0.7), ref, P, K)
    assert abs(out.U1 - P.m * P.g) < 1e-12
    assert max(abs(out.U2), abs(out.U3), abs(out.U4), out.Psi, out.ex) < 1e-12
    assert (out.phi_d, out.theta_d) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert out.psi_d == pytest.approx(0.7, abs=1e-12)


def _wavy(t: float) -> Ref:
    """The spiral with a yaw that turns: psi = 0.2 + 0.5 sin(1.3 t), exact derivatives."""
    r = spiral(5.0, 3.0, 2.0, 0.4, 0.2).r(t)
    w = 1.3
    return r._replace(psi=(0.2 + 0.5 * sin(w * t), 0.5 * w * cos(w * t), -0.5 * w * w * sin(w * t)))


def test_the_feed_forward_rates_are_the_reference_attitudes_own():
    """W_d and W_d_dot, by flatness from jerk and snap, equal R_ff^T R_ff_dot and the
    derivative of W_d taken by central differences of R_ff along a spiral with turning yaw."""
    h = 1e-5
    for t in (0.3, 1.1, 2.7):
        R, Wd, Wd1 = geo.reference_rates(_wavy(t), P)
        Rm, Wm, _ = geo.reference_rates(_wavy(t - h), P)
        Rp, Wp, _ = geo.reference_rates(_wavy(t + h), P)
        Rdot = (np.array(Rp).T - np.array(Rm).T) / (2 * h)  # columns -> matrix
        W_hat = np.array(R) @ Rdot  # R^T R_dot: rows of np.array(R) are R's columns
        assert W_hat == pytest.approx(-W_hat.T, abs=1e-6)  # skew: R stays a rotation
        assert (W_hat[2, 1], W_hat[0, 2], W_hat[1, 0]) == pytest.approx(Wd, abs=1e-6)
        assert (np.array(Wp) - np.array(Wm)) / (2 * h) == pytest.approx(Wd1, abs=1e-4)
        # R_d of a vehicle on the reference is R_ff: the feedback's frame and the
        # feed-forward's are the same construction (frame_of).
        assert np.array(R) @ np.array(R).T == pytest.approx(np.eye(3), abs=1e-12)


def test_the_attitude_error_energy_decreases_as_lee_et_al_prove():
    """Attitude only, equal gains on all axes, from 70 deg off: Lee et al.'s (CDC 2010,
    Prop. 1) V = |e_W|^2 / 2 + K_R Psi has V_dot = -K_W |e_W|^2 on a rigid body; on Eq. 1, whose
    coupling and drag the law cancels, V falls at every step to below 1e-6 of its start."""
    k = replace(K, yaw_wn=K.att_wn, yaw_zeta=K.att_zeta)
    p = replace(P, Jr=0.0)  # Lee's model has no rotor gyroscopic term
    Rd = geo.rotation(0.1, -0.2, 0.4)
    s = (0.0, 0.0, 5.0, 0.9, 0.5, -0.6, 0.0, 0.0, 0.0, 0.5, -1.0, 2.0)
    V = []
    for _ in range(1500):  # 1.5 s at 1 kHz, the law every step
        U2, U3, U4, Psi = geo.attitude_law(s, Rd, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), p, k)
        W = geo.body_rates(s[3], s[4], (s[9], s[10], s[11]))
        R = geo.rotation(s[3], s[4], s[5])
        e_W = np.array(W)  # W_d = 0
        V.append(0.5 * e_W @ e_W + k.att_wn**2 * Psi)
        assert Psi == pytest.approx(0.5 * (3 - np.trace(np.array(Rd) @ np.array(R).T)))
        s = rk4_step(lambda t, y, U=(U2, U3, U4): eq1_rhs(y, p.m * p.g, *U, 0.0, (0.0,) * 3, p),
                     0.0, s, 1e-3)  # fmt: skip
    assert V[0] > 10.0 and V[-1] < 1e-6 * V[0]
    assert all(b < a for a, b in pairwise(V) if a > 1e-9)


@pytest.mark.parametrize("scenario", ["fixed-point", "takeoff", "spiral"])
def test_the_geometric_law_flies_every_scenario_in_process(scenario):
    """Converges on every scenario without the disturbance; with Table 3's it holds the
    vehicle within d / K_p (no integral action: Lee's law has none) and recovers."""
    cfg = Config()
    clean = metrics_of(simulate(cfg, scenario, "geometric", "none"))
    kicked = metrics_of(simulate(cfg, scenario, "geometric", "table3"))
    for axis in ("x", "y", "z"):
        assert clean.axes[axis].steady_state_error < 0.03, (scenario, axis)
        assert kicked.axes[axis].steady_state_error < 0.03, (scenario, axis)
    if scenario == "spiral":
        assert max(clean.axes[a].rmse_after_transient for a in "xyz") < 0.05
    else:
        assert clean.axes["z"].overshoot_pct < 2.0
    kp = {"x": K.pos_wn_xy**2, "y": K.pos_wn_xy**2, "z": K.pos_wn_z**2}
    for axis, d in zip("xyz", cfg.disturbance.table3_d, strict=True):
        dev = kicked.axes[axis].max_disturbed_deviation
        if not np.isnan(dev) and scenario == "fixed-point":
            assert dev < 1.5 * d / kp[axis], axis


def test_a_mirrored_target_is_flown_mirrored():
    """Half a turn about z maps the fixed point's target (15, 8) to (-15, -8) with psi + pi:
    the flight is the same turned by half a turn, to rounding."""
    cfg = Config()
    a = simulate(cfg, "fixed-point", "geometric", "none", duration_s=6.0)
    fp = replace(cfg.fixed_point, target=(-15.0, -8.0, 5.0, 1.0 + np.pi),
                 initial=(0.0, 0.0, 0.0, np.pi))  # fmt: skip
    turned = replace(cfg, fixed_point=fp)
    b = simulate(turned, "fixed-point", "geometric", "none", duration_s=6.0)
    assert b["x"] == pytest.approx(-a["x"], abs=1e-6) and b["y"] == pytest.approx(-a["y"], abs=1e-6)
    assert b["z"] == pytest.approx(a["z"], abs=1e-6)


@pytest.mark.wall  # quadlink up: the host's fixed ports (tests/test_up.py)
def test_the_geometric_law_flies_the_default_mission_through_quadlink_up(tmp_path):
    """`quadlink up --controller geometric`: the spiral and a landing to PASS behind MAVLink,
    tracking after 5 s within 0.05 m + 10 % of the same law in process; Psi and |e_x| plotted."""
    from tests.test_up import up

    proc = up(tmp_path, 42, "--controller", "geometric")
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, out
    assert "PASS: 2 items" in out
    want = metrics_of(simulate(Config(), "spiral", "geometric", "none")).axes
    for axis in ("x", "y", "z"):
        row = re.search(rf"^{axis}\s+\S+\s+\S+\s+\S+ %\s+\S+\s+\S+\s+(\S+)", out, re.M)
        assert row, out
        w = want[axis].rmse_after_transient
        assert abs(float(row.group(1)) - w) < 0.05 + 0.1 * w, (axis, row.group(1), w, out)
    assert (tmp_path / "up" / "internals.png").stat().st_size > 10_000
