"""The compiled hybrid laws (controller.kernel) command exactly what the pure-Python laws do: the
same rotor speeds, internals and next controller state bit for bit, over random states,
references and controller states, both switchings, both airframes, the feedforward on and off,
allocations inside and beyond the rotors' range; and a whole flight through the in-process
runner is the same row for row."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadlink.common import mavlink_codec as codec
from quadlink.config import Config
from quadlink.controller import flight, kernel
from quadlink.controller.laws import HybridState
from quadlink.controller.references import Ref
from quadlink.simulate import simulate

pytestmark = pytest.mark.skipif(kernel.KERNEL is None, reason=kernel.warm())

CFG = Config()


def floats(limit: float):
    return st.floats(-limit, limit, allow_nan=False)


def axis(limit: float):
    return st.tuples(*[floats(limit)] * 5)


STATES = st.tuples(
    floats(100), floats(100), floats(50), floats(1.5), floats(1.5), floats(7),
    floats(15), floats(15), floats(15), floats(8), floats(8), floats(8),
)  # fmt: skip
REFS = st.builds(Ref, axis(100), axis(100), axis(50), st.tuples(floats(7), floats(3), floats(3)))
CONTROLLER = st.builds(
    HybridState, floats(20), floats(20), st.tuples(*[floats(50)] * 3),
    st.tuples(*[floats(50)] * 3), floats(2000),
)  # fmt: skip


def both(laws, s, ref, c, dt):
    compiled = flight.control_step(laws, s, ref, c, dt)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(kernel, "KERNEL", None)
        python = flight.control_step(laws, s, ref, c, dt)
    return compiled, python


@settings(max_examples=400, deadline=None)
@given(
    s=STATES,
    ref=REFS,
    c=CONTROLLER,
    kind=st.sampled_from(["hybrid", "hybrid-bl"]),
    airframe=st.sampled_from(["plus", "quad-x"]),
    feedforward=st.booleans(),
    dt=st.sampled_from([0.004, 0.001, 0.01]),
)
def test_the_compiled_laws_are_the_python_laws_bit_for_bit(s, ref, c, kind, airframe,
                                                           feedforward, dt):  # fmt: skip
    gains = replace(CFG.gains, attitude_feedforward=feedforward)
    laws = flight.make_laws(
        kind, CFG.nominal, gains, CFG.pid, replace(CFG.rotor, airframe=airframe)
    )
    compiled, python = both(laws, s, ref, c, dt)
    assert compiled == python  # tuples of floats: equal means bit for bit (no NaN here)
    assert all(type(v) is float for v in compiled[0].w)


def test_saturated_and_non_finite_inputs_give_the_same_commands():
    """Demands far beyond the rotors' range (every desaturation step acts) and a NaN state:
    the two paths still agree (NaN compared as NaN). An infinite angle is not compared:
    Python's math.cos raises on it where the compiled one gives NaN."""
    laws = flight.make_laws("hybrid-bl", CFG.nominal, CFG.gains, CFG.pid, CFG.rotor)
    ref = Ref((50.0, 0, 0, 0, 0), (-50.0, 0, 0, 0, 0), (80.0, 0, 0, 0, 0), (3.0, 0, 0))
    c0 = flight.control_init(laws, (0.0,) * 12, ref)
    saturated = []
    for s in [(0.0,) * 12, (0.0, 0.0, 0.0, 1.4, -1.4, 0.0, 0, 0, -20.0, 8.0, -8.0, 8.0),
              (math.nan,) + (0.0,) * 11, (0.0,) * 3 + (math.nan,) + (0.0,) * 8]:  # fmt: skip
        for c in (c0, c0._replace(f_phi=(1.2, 0.0, 0.0), f_theta=(-1.2, 0.0, 0.0))):
            (out_c, c_c), (out_p, c_p) = both(laws, s, ref, c, 0.004)
            assert repr((out_c, c_c)) == repr((out_p, c_p)), s
            saturated.append(out_c.allocation.saturated)
    assert any(saturated) and not all(saturated)


@pytest.mark.parametrize("scenario", ["fixed-point", "takeoff", "spiral"])
def test_a_paper_scenario_flown_compiled_is_flown_in_python_row_for_row(scenario, monkeypatch):
    """The in-process runner (quadlink.simulate), 10 s of the scenario under Table 3's
    disturbance: every logged row (state, references, inputs, internals) the same."""
    compiled = simulate(CFG, scenario, "hybrid-bl", "table3", duration_s=10.0)
    monkeypatch.setattr(kernel, "KERNEL", None)
    python = simulate(CFG, scenario, "hybrid-bl", "table3", duration_s=10.0)
    assert compiled.log.tobytes() == python.log.tobytes()
    assert abs(compiled["x"][-1] - compiled["x_d"][-1]) < 1.0  # it flew the scenario


@settings(max_examples=400, deadline=None)
@given(
    p=st.tuples(floats(1e4), floats(1e4), floats(1e3)),
    q=st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: sum(c * c for c in q) > 1e-6),
    v=st.tuples(*[floats(50)] * 3),
    omega=st.tuples(*[floats(20)] * 3),
)
def test_the_compiled_state_from_odometry_is_the_python_one_bit_for_bit(p, q, v, omega):
    """The controller's state from each ODOMETRY (any attitude, the quaternion as the float32s
    of the wire leave it, not quite unit)."""
    compiled = kernel.state_from_odometry(*p, list(q), v, omega)
    python = codec.state_from_odometry(*p, q, v, omega)
    assert compiled == python
    assert all(type(c) is float for c in compiled)
