"""The example law's own tests: what it asks for at hover, its symmetry, its refusals, and how
it flies quadlink's plant (the in-process runner, the same code the vehicle process flies)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from quadlink_pd_law import PD_PARAMS, make_law

from quadlink.config import Config
from quadlink.controller.plugins import load_plugin
from quadlink.controller.references import fixed_point
from quadlink.simulate import simulate

CFG = Config()
P, ROTORS = CFG.plant, CFG.rotor


def at_rest(x=0.0, y=0.0, z=2.0, psi=0.0):
    return (x, y, z, 0.0, 0.0, psi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_at_its_reference_at_rest_it_asks_for_the_weight_and_no_moment():
    law = make_law(P, ROTORS, {})
    s = at_rest(1.0, -2.0, 3.0, 0.4)
    out, _ = law.step(s, fixed_point(1.0, -2.0, 3.0, 0.4).r(0.0), law.engage(s, None), 0.004)
    U1, U2, U3, U4 = out.U
    assert pytest.approx(P.m * P.g) == U1
    assert pytest.approx((0.0, 0.0, 0.0), abs=1e-12) == (U2, U3, U4)
    assert out.attitude_d == pytest.approx((0.0, 0.0, 0.4), abs=1e-12)


def test_an_error_ahead_tilts_it_forward_and_a_mirrored_one_mirrors_the_tilt():
    law = make_law(P, ROTORS, {})
    s = at_rest()
    c = law.engage(s, None)
    ahead, _ = law.step(s, fixed_point(1.0, 0.0, 2.0, 0.0).r(0.0), c, 0.004)
    behind, _ = law.step(s, fixed_point(-1.0, 0.0, 2.0, 0.0).r(0.0), c, 0.004)
    left, _ = law.step(s, fixed_point(0.0, 1.0, 2.0, 0.0).r(0.0), c, 0.004)
    assert ahead.attitude_d[1] > 0.0 and ahead.attitude_d[0] == pytest.approx(0.0, abs=1e-12)
    assert behind.attitude_d[1] == pytest.approx(-ahead.attitude_d[1])
    assert behind.U[2] == pytest.approx(-ahead.U[2])  # U3, the pitch moment
    # +y needs a roll to the left: phi < 0 (Eq. 1's y row: -sin(phi) at psi = 0).
    assert left.attitude_d[0] < 0.0 and left.attitude_d[0] == pytest.approx(-ahead.attitude_d[1])


def test_its_factory_refuses_what_it_does_not_know_and_negative_gains():
    with pytest.raises(ValueError, match="unknown parameter"):
        make_law(P, ROTORS, {"pd_kp": 1.0})
    with pytest.raises(ValueError, match="pd_kd_z"):
        make_law(P, ROTORS, {"pd_kd_z": -1.0})
    assert make_law(P, ROTORS, {"pd_kp_z": 9.0}).params == {**PD_PARAMS, "pd_kp_z": 9.0}


def test_it_flies_the_papers_fixed_point_and_spiral_on_quadlinks_plant():
    plugin = load_plugin("pd", {})  # by its entry point: the package is installed
    fp = simulate(CFG, "fixed-point", "pd", "none", plugin=plugin)
    assert fp.failure is None and fp.columns[31:36] == ("e_x", "e_y", "e_z", "e_psi", "tilt_d")
    end = fp.log[-1]
    target = CFG.fixed_point.target
    assert math.dist((fp["x"][-1], fp["y"][-1], fp["z"][-1]), target[:3]) < 0.02
    assert abs(fp["psi"][-1] - target[3]) < 0.01
    assert abs(fp["e_x"][-1]) < 0.02 and end[fp.columns.index("tilt_d")] < 0.01
    sp = simulate(CFG, "spiral", "pd", "none", plugin=plugin)
    after = sp["t"] >= 5.0
    err = np.hypot(sp["x"] - sp["x_d"], sp["y"] - sp["y_d"])[after]
    assert float(np.sqrt(np.mean(err**2))) < 0.1  # m: the hybrid-bl law's is 0.06
