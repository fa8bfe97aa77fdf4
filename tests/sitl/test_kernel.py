"""The compiled plant (sitl.kernel), ground truth (sitl.truth) and period (sitl.period) give
exactly what the pure-Python code gives: the same state, rotor speeds, wire state and readings
bit for bit, over random states in the air and on the ground, random rotor commands, every
disturbance kind, motor lag or none, one to eight physics steps a period."""

from __future__ import annotations

from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadlink.common.frames import to_wire
from quadlink.config import Config
from quadlink.sitl import kernel, period, plant, truth
from quadlink.sitl.disturbances import KINDS, make_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.mixing import AIRFRAMES
from quadlink.sitl.sensors import true_readings

pytestmark = pytest.mark.skipif(kernel.KERNEL is None, reason=kernel.warm())

CFG = Config()
DISTURBANCES = {kind: make_disturbance(CFG.disturbance, CFG.plant, kind) for kind in KINDS}


def angles(limit: float):
    return st.floats(-limit, limit, allow_nan=False)


STATES = st.builds(
    State,
    x=st.floats(-100, 100), y=st.floats(-100, 100),
    z=st.one_of(st.just(0.0), st.floats(-0.01, 0.05), st.floats(0.0, 50.0)),
    phi=angles(1.2), theta=angles(1.2), psi=angles(3.2),
    x_dot=st.floats(-10, 10), y_dot=st.floats(-10, 10), z_dot=st.floats(-10, 10),
    phi_dot=angles(5), theta_dot=angles(5), psi_dot=angles(5),
)  # fmt: skip


def both(*args):
    compiled = plant.plant_advance(*args)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(plant, "KERNEL", None)
        python = plant.plant_advance(*args)
    return compiled, python


# One control period: a state, the motor commands, the disturbance, the time, the steps.
PERIODS = dict(
    s=STATES,
    u=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
    kind=st.sampled_from(KINDS),
    t_us=st.integers(0, 60_000_000),
    n=st.integers(1, 8),
)


@settings(max_examples=300, deadline=None)
@given(**PERIODS, tau=st.sampled_from([0.0, 0.02]))
def test_the_compiled_plant_is_the_python_plant_bit_for_bit(s, u, kind, t_us, n, tau):
    rotor = replace(CFG.rotor, tau=tau)
    w_cmd = tuple(ui * rotor.omega_max for ui in u)
    w = tuple(0.9 * wc for wc in w_cmd)
    compiled, python = both(s, w, w_cmd, t_us, 1000, n, CFG.plant, rotor,
                            DISTURBANCES[kind])  # fmt: skip
    assert compiled == python  # tuples of floats: equal means bit for bit (no NaN here)
    assert all(type(v) is float for v in compiled[0])


def test_a_hover_flight_of_a_minute_is_the_same_bit_for_bit(monkeypatch):
    """Sixty seconds, 15 000 periods, the Table 3 disturbance: no drift between the two."""
    p, r = CFG.plant, CFG.rotor
    hover = (p.m * p.g / (4 * p.kt)) ** 0.5
    d = DISTURBANCES["table3"]

    def fly():
        s, w = State(z=2.0), (hover,) * 4
        for k in range(15_000):
            s, w = plant.plant_advance(s, w, (hover * 1.001,) * 4, k * 4000, 1000, 4, p, r, d)
        return s

    compiled = fly()
    with monkeypatch.context() as m:
        m.setattr(plant, "KERNEL", None)
        python = fly()
    assert compiled == python
    assert compiled.z > 2.0  # it climbed: the flight was in the air, not resting


def test_an_edit_of_any_compiled_source_moves_the_cache(tmp_path):
    """numba's own cache checks only the compiled function's file; quadlink.common.compiled's
    directory follows every source (an edit of Eq. 1 in dynamics.py must not leave the cached
    RK4 flying the old one)."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    stage = tmp_path / "quadlink"
    shutil.copytree(root / "quadlink", stage)
    for package in ("sitl", "controller", "bridge"):
        shutil.copytree(root / package, stage / package)

    def cache_dir() -> str:
        code = "from quadlink.common import compiled; print(compiled.cache_dir())"
        env = {"PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
               "PATH": "/usr/bin:/bin"}  # fmt: skip
        out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                             capture_output=True, text=True, check=True,
                             timeout=60).stdout.strip()  # fmt: skip
        assert out.startswith(str(tmp_path / "cache")), out
        return out

    before = cache_dir()
    assert cache_dir() == before  # the same sources, the same cache
    with (stage / "sitl" / "dynamics.py").open("a") as f:
        f.write("\n# an edit\n")
    assert cache_dir() != before


@settings(max_examples=300, deadline=None)
@given(
    s=STATES,
    u=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
    d_t=st.tuples(*[st.floats(-5.0, 5.0)] * 3),
    airframe=st.sampled_from(["plus", "quad-x"]),
    ground=st.booleans(),
)
def test_the_compiled_ground_truth_is_the_python_one_bit_for_bit(s, u, d_t, airframe, ground):
    """What the simulator sends of each period's state (sitl.truth: acceleration, to_wire),
    resting on the ground or in the air."""
    rotor = replace(CFG.rotor, airframe=airframe, ground=ground)
    w = tuple(ui * rotor.omega_max for ui in u)
    t = truth.Truth(CFG.plant, rotor)
    compiled = t(s, w, d_t)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(truth, "KERNEL", None)
        python = t(s, w, d_t)
    assert compiled == python
    a = plant.acceleration_at(s, w, d_t, CFG.plant, ground, AIRFRAMES[airframe])
    assert python == to_wire(s, a, CFG.plant.g)


@settings(max_examples=300, deadline=None)
@given(**PERIODS, airframe=st.sampled_from(["plus", "quad-x"]), ground=st.booleans(),
       home_alt=st.floats(-100.0, 3000.0))  # fmt: skip
def test_the_compiled_period_is_the_python_period_bit_for_bit(s, u, kind, t_us, n, airframe,
                                                              ground, home_alt):  # fmt: skip
    """sitl.period's one call: plant_advance, then the truth and the perfect readings of the
    period's end, as the simulator computes them in Python; a period it gives back (None) is
    one in which the ground may act."""
    rotor = replace(CFG.rotor, airframe=airframe, ground=ground)
    w_cmd = tuple(ui * rotor.omega_max for ui in u)
    d, field, t_end = DISTURBANCES[kind], CFG.sitl.mag_field_ned_gauss, t_us + 1000 * n
    compiled = period.Period(CFG.plant, rotor, 1000, n, field, home_alt)(s, w_cmd, t_us, t_end, d)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(plant, "KERNEL", None)
        m.setattr(truth, "KERNEL", None)
        s_end, w_end = plant.plant_advance(s, (0.0,) * 4, w_cmd, t_us, 1000, n, CFG.plant, rotor, d)
        wire = truth.Truth(CFG.plant, rotor)(s_end, w_end, d(t_end * 1e-6))
        python = (s_end, w_end, wire, true_readings(wire, field, home_alt))
    if compiled is None:
        assert ground  # without a ground plane every period is flown compiled
        return
    assert compiled == python
    assert all(type(v) is float for v in compiled[0])


def test_a_period_in_the_air_is_flown_compiled_and_a_motor_lag_is_left_to_python():
    p, field = CFG.plant, CFG.sitl.mag_field_ned_gauss
    hover = (p.m * p.g / (4 * p.kt)) ** 0.5
    args = (State(z=5.0), (hover,) * 4, 4000, 8000, DISTURBANCES["none"])
    assert period.Period(p, CFG.rotor, 1000, 4, field, 0.0)(*args) is not None
    lag = replace(CFG.rotor, tau=0.02)
    assert period.Period(p, lag, 1000, 4, field, 0.0)(*args) is None
    on_ground = (State(z=0.0), (0.0,) * 4, 4000, 8000, DISTURBANCES["none"])
    assert period.Period(p, CFG.rotor, 1000, 4, field, 0.0)(*on_ground) is None
