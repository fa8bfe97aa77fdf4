"""Control laws as plug-ins (controller.plugins, controller.flight.PluginLaw): a law named as
package.module:factory or by its entry point flies in process, in the controller process and
in `quadlink up`, with its parameters from [law] and as MAVLink parameters; a name that does
not resolve is one line and exit status 2 before anything starts; a law that fails is caught,
said, and the built-in law takes over and lands. The example law is examples/pd-law
(scripts/_venv.sh installs it)."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.schema import ConfigError
from quadlink.config import Config
from quadlink.controller import flight
from quadlink.controller.plugins import find_factory, load_laws, load_plugin
from quadlink.controller.references import fixed_point
from quadlink.simulate import simulate
from tests.vehicle_stack import vehicle_stack

ROOT = Path(__file__).resolve().parents[1]

CFG = Config()
HOVER = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
# A law that flies the example law until it is FAIL_AT_Z high, then does what FAILURE says:
# written to a file, so the controller process can import it (PYTHONPATH).
FAILING = """
import math, time
from quadlink_pd_law import make_law as pd

FAILURE = {failure!r}
FAIL_AT_Z = {at_z!r}  # m: fails once this high (in flight, after the take-off's first metres)

class Failing:
    name, internals = "failing", ("e_x", "e_y", "e_z", "e_psi", "tilt_d")

    def __init__(self, p, rotors, params):
        self.pd = pd(p, rotors, params)
        self.p, self.rotors, self.params = p, rotors, self.pd.params

    def engage(self, s, ref):
        return self.pd.engage(s, ref)

    def step(self, s, ref, c, dt):
        out, c = self.pd.step(s, ref, c, dt)
        if s[2] < FAIL_AT_Z:
            return out, c
        if FAILURE == "raise":
            raise RuntimeError("the law's own bug")
        if FAILURE == "nan":
            return out._replace(U=(math.nan, *out.U[1:])), c
        if FAILURE == "shape":
            return out._replace(U=out.U[:3]), c
        if FAILURE == "slow":
            time.sleep(0.006)  # longer than the 4 ms control period
        return out, c

def make(p, rotors, params):
    return Failing(p, rotors, params)
"""


def failing_module(tmp_path, failure: str, at_z: float, name: str = "failing_law") -> str:
    (tmp_path / f"{name}.py").write_text(FAILING.format(failure=failure, at_z=at_z))
    return f"{name}:make"


def quadlink(*args: str, env: dict | None = None, timeout: float = 60.0):
    return subprocess.run([sys.executable, "-m", "quadlink", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)  # fmt: skip


# ------------------------------------------------------------------ finding and building a law
def test_a_law_is_found_by_its_entry_point_and_as_module_colon_factory():
    by_entry_point = find_factory("pd")
    assert by_entry_point is find_factory("quadlink_pd_law:make_law")
    law = load_laws("pd", CFG)
    assert (law.kind, law.family, law.name) == ("pd", "plugin", "pd")
    assert law.internals == ("e_x", "e_y", "e_z", "e_psi", "tilt_d")
    assert law.plugin.params["pd_kp_xy"] == 4.0  # every parameter, its defaults included
    assert load_plugin("hybrid-bl", {}) is None  # a built-in is no plug-in


@pytest.mark.parametrize(("name", "says"), [
    ("lqr", "not a built-in (hybrid, hybrid-bl, pid, geometric), not an entry point of "
            "quadlink.controllers (installed: pd"),
    ("no_such_module:make", "cannot import no_such_module: ModuleNotFoundError"),
    ("quadlink_pd_law:nothing", "quadlink_pd_law has no nothing"),
    ("quadlink_pd_law:PD_PARAMS", "PD_PARAMS is not callable"),
])  # fmt: skip
def test_a_name_that_does_not_resolve_says_why_in_one_line(name, says):
    with pytest.raises(ConfigError, match=re.escape(says)):
        load_laws(name, CFG)


def test_what_a_factory_builds_is_checked_before_it_flies():
    def plugin(factory, **params):
        return flight.Plugin("mine", factory, params)

    def build(p):
        return flight.make_laws("mine", CFG.nominal, CFG.gains, CFG.pid, CFG.rotor, p)

    pd = find_factory("pd")
    with pytest.raises(ValueError, match="its factory failed: ValueError: unknown parameter"):
        build(plugin(pd, pd_kp=1.0))
    with pytest.raises(ValueError, match="has no engage, step"):
        build(plugin(lambda p, r, k: type("Half", (), {"name": "x", "internals": ()})()))

    class LongNames:
        name, internals, params = "x", ("a_name_too_long",), {"ok": 1.0}
        engage = step = None

    with pytest.raises(ValueError, match="a_name_too_long"):
        build(plugin(lambda p, r, k: LongNames()))
    # [law] names a parameter the law does not have: the law is not built.
    with pytest.raises(ValueError, match="no parameter nope; it has ok"):
        build(plugin(lambda p, r, k: type("L", (LongNames,), {"internals": ()})(), nope=2.0))


def test_the_config_files_law_table_sets_its_parameters(tmp_path):
    from quadlink.config import load_config

    path = tmp_path / "law.toml"
    path.write_text("[law]\npd_kp_z = 9.0\npd_ki_z = 0\n")
    law = load_laws("pd", load_config(path))
    assert (law.params["pd_kp_z"], law.params["pd_ki_z"]) == (9.0, 0.0)
    path.write_text('[law]\npd_kp_z = "fast"\n')
    with pytest.raises(ConfigError, match="pd_kp_z = 'fast': must be a finite number"):
        load_config(path)
    path.write_text("[law]\npd_kp_z = -1.0\n")
    r = quadlink("simulate", "--controller", "pd", "--config", str(path), "--out",
                 str(tmp_path / "x"))  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "controller 'pd': its factory failed: ValueError: pd_kp_z must be" in r.stderr


@pytest.mark.parametrize("command", [
    ("simulate",), ("report", "--out", "{tmp}/r.md"), ("controller",), ("controller", "--vehicle"),
    ("up", "--out", "{tmp}/up"),
])  # fmt: skip
def test_an_unresolvable_law_stops_every_command_before_it_starts(tmp_path, command):
    args = [a.format(tmp=tmp_path) for a in command]
    t0 = time.monotonic()
    r = quadlink(*args, "--controller", "nowhere:make")
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.splitlines() == [
        f"quadlink {command[0]}: error: controller 'nowhere:make': cannot import nowhere: "
        "ModuleNotFoundError: No module named 'nowhere'"
    ]
    assert time.monotonic() - t0 < 30  # no connection waited for: nothing started
    assert not (tmp_path / "up").exists() and not (tmp_path / "r.md").exists()


# ------------------------------------------------------------------ each period's output checked
@pytest.mark.parametrize(("out", "says"), [
    (flight.LawOutput((math.nan, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), "U is (nan, 0.0, 0.0, 0.0)"),
    (flight.LawOutput((1.0, 0.0, 0.0), (0.0, 0.0, 0.0)), "U has 3 values: expected 4"),
    (flight.LawOutput((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0,)),
     "internals has 1 values: expected 5"),
    (flight.LawOutput((1.0, 0.0, 0.0, 0.0), None), "attitude_d is None: expected 3 numbers"),
    ((1.0, 2.0), "U is 1.0: expected 4 numbers"),
    ("bang", "step() gave 'bang': expected a LawOutput"),
])  # fmt: skip
def test_an_output_that_cannot_be_flown_is_a_law_failure(out, says):
    with pytest.raises(flight.LawFailure, match=re.escape(says)):
        flight.checked(out, 5, CFG.nominal, CFG.rotor)


def test_rotor_speeds_a_law_allocates_itself_are_held_to_the_rotors_range():
    r = CFG.rotor
    out = flight.checked(flight.LawOutput((0.0,) * 4, (0.0, 0.0, 0.0), (), (700.0, 1500.0, -5.0,
                         700.0)), 0, CFG.nominal, r)  # fmt: skip
    assert out.allocation.w == (700.0, r.omega_max, r.omega_min, 700.0)
    assert out.allocation.thrust_scale < 1.0
    # Eq. 2 of the speeds flown: what the plant gets.
    assert out.U[0] == pytest.approx(CFG.nominal.kt * (2 * 700.0**2 + r.omega_max**2))


def test_a_law_fails_when_its_periods_run_over_in_a_row_not_now_and_then():
    count, why = 0, None
    for elapsed in (0.005, 0.005, 0.001, *(0.005,) * 9):  # one on time: the count restarts
        count, why = flight.overran(count, elapsed, 0.004, 10)
        assert why is None
    count, why = flight.overran(count, 0.005, 0.004, 10)
    assert count == 10 and why == "10 periods running over the 4 ms period"


def test_a_law_that_fails_mid_flight_hands_over_to_the_built_in_law(tmp_path, monkeypatch):
    """In process: the law raises from 2 m up on the way to the fixed point; Run.failure says
    when and why, and hybrid-bl, engaged where it failed, flies the rest to the point."""
    monkeypatch.syspath_prepend(str(tmp_path))
    name = failing_module(tmp_path, "raise", 2.0)
    run = simulate(CFG, "fixed-point", name, "none", plugin=load_plugin(name, {}))
    t_fail, why = run.failure
    assert why == "RuntimeError: the law's own bug"
    k = round(t_fail / run.dt)
    assert run["z"][k] >= 2.0 > run["z"][k - 1]  # it failed where it was told to
    assert math.isnan(run["e_x"][k]) and not math.isnan(run["e_x"][k - 1])
    target = CFG.fixed_point.target
    assert math.dist((run["x"][-1], run["y"][-1], run["z"][-1]), target[:3]) < 0.05


def test_the_readmes_own_law_flies_the_take_off_staircase(tmp_path, monkeypatch):
    """README "Bring your own controller": its mylaw.py, as printed, climbs the staircase and
    its parameters and internals are what the text says."""
    readme = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(# mylaw\.py.*?)```", readme, re.S)
    assert code, "README: the mylaw.py example is gone"
    (tmp_path / "mylaw.py").write_text(code.group(1))
    monkeypatch.syspath_prepend(str(tmp_path))
    law = load_laws("mylaw:make", replace(CFG, law={"kp": 5.0}))
    assert law.params == {"kp": 5.0, "kd": 3.0, "katt": 100.0}  # QGC: KP, KD, KATT
    run = simulate(CFG, "takeoff", "mylaw:make", "none", plugin=law.plugin)
    assert run.failure is None and "e_z" in run.columns
    step = round(CFG.takeoff.T / run.dt)  # the end of each 1 m step
    for k in range(step - 1, len(run.log), step):
        assert abs(run["z"][k] - run.trajectory.r(k * run.dt).z[0]) < 0.05


def test_the_built_in_laws_own_errors_are_not_swallowed():
    laws = flight.make_laws("hybrid-bl", CFG.nominal, CFG.gains, CFG.pid, CFG.rotor)
    # A short state is quadlink's own bug, not a plug-in's failure: it must surface, not hand over.
    with pytest.raises(IndexError, match="out of range"):
        flight.guarded_step(laws, HOVER[:6], fixed_point(0, 0, 2, 0).r(0.0), None, 0.004)


# ------------------------------------------------------------------ behind MAVLink
def params(gcs) -> dict[str, float]:
    gcs.send(mavlink2.MAVLink_param_request_list_message(1, 1))
    first = gcs.next("PARAM_VALUE", 5.0)
    out = {first.param_id: first.param_value}
    while len(out) < first.param_count:
        m = gcs.next("PARAM_VALUE", 5.0)
        out[m.param_id] = m.param_value
    return out


def test_the_vehicle_flies_a_plug_in_with_its_parameters_and_internals_on_mavlink(tmp_path):
    """`quadlink controller --vehicle --controller pd`: its parameters are MAVLink parameters
    (QL_CTRL 2 the plug-in), a PARAM_SET the law refuses is refused, one it takes changes the
    flight; its internals come by name (NAMED_VALUE_FLOAT) beside QL_LAWS; QL_CTRL switches
    to the built-in law and back in the air, the altitude held."""
    with vehicle_stack(tmp_path, "--scenario", "fixed-point", "--controller", "pd",
                       config="[law]\npd_kp_z = 5.0\n") as gcs:  # fmt: skip
        gcs.next("LOCAL_POSITION_NED")
        got = params(gcs)
        assert got["QL_CTRL"] == 2.0 and got["PD_KP_Z"] == 5.0 and got["PD_KP_XY"] == 4.0
        assert all(n.startswith("PD_") for n in list(got)[-12:])  # the plug-in's: last
        assert gcs.command(400, 1.0).result == 0
        assert gcs.command(22).result == 0  # take-off to 2.5 m
        gcs.next("STATUSTEXT", 30.0, lambda m: "takeoff complete" in m.text)
        e_z = gcs.next("NAMED_VALUE_FLOAT", 3.0, lambda m: m.name == "e_z")
        ql = gcs.next("DEBUG_FLOAT_ARRAY", 1.0)
        assert ql.time_usec // 1000 == e_z.time_boot_ms and ql.data[2] == e_z.value
        assert abs(e_z.value) < 0.1
        gcs.send(mavlink2.MAVLink_param_set_message(1, 1, b"PD_KD_Z", -1.0, 9))
        gcs.next("PARAM_ERROR", 3.0, lambda m: m.param_id == "PD_KD_Z")
        gcs.text(lambda t: "PD_KD_Z" in t and "pd_kd_z must be finite and >= 0" in t, 0)
        assert gcs.param_set("PD_KP_XY", 6.0).param_value == 6.0
        assert gcs.param_set("QL_CTRL", 0.0).param_value == 0.0  # the hybrid laws, in the air
        gcs.next("DEBUG_FLOAT_ARRAY", 3.0)
        since = len(gcs.seen)  # QL_LAWS's slots name the hybrid laws' internals: no named values
        time.sleep(1.0)
        gcs.next("DEBUG_FLOAT_ARRAY", 3.0)
        assert not [m for m in gcs.seen[since:] if m.get_type() == "NAMED_VALUE_FLOAT"]
        assert abs(gcs.next("LOCAL_POSITION_NED").z + 2.5) < 0.3
        assert gcs.param_set("QL_CTRL", 2.0).param_value == 2.0
        gcs.next("NAMED_VALUE_FLOAT", 3.0, lambda m: m.name == "tilt_d")
        assert params(gcs)["PD_KP_XY"] == 6.0  # kept across the switches
        time.sleep(1.0)
        assert abs(gcs.next("LOCAL_POSITION_NED").z + 2.5) < 0.3


@pytest.mark.parametrize(("failure", "says"), [
    ("nan", "U is (nan"),
    ("shape", "U has 3 values: expected 4"),
    ("raise", "RuntimeError: the law's own bug"),
    ("slow", "10 periods running over the 4 ms"),
])  # fmt: skip
def test_a_law_that_fails_in_flight_is_said_and_the_vehicle_lands(tmp_path, monkeypatch,
                                                                  failure, says):  # fmt: skip
    """As PX4 falls back when its controller's output is unusable: STATUSTEXT CRITICAL (in the
    record too), the built-in law flying, [failsafe] law_failure_action (land) taken; the
    vehicle comes down where it was and disarms."""
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    name = failing_module(tmp_path, failure, 1.5)
    with vehicle_stack(tmp_path, "--scenario", "fixed-point", "--controller", name) as gcs:
        gcs.next("LOCAL_POSITION_NED")
        assert gcs.command(400, 1.0).result == 0
        assert gcs.command(22).result == 0  # take-off to 2.5 m: it fails at 1.5 m
        text = gcs.next("STATUSTEXT", 30.0, lambda m: m.text.startswith("Controller failed"))
        assert text.severity == mavlink2.MAV_SEVERITY_CRITICAL and says[:30] in text.text
        gcs.next("STATUSTEXT", 3.0, lambda m: m.text == "hybrid-bl took over: land")
        gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed, disarmed
        down = gcs.next("LOCAL_POSITION_NED")
        # Its highest point: it failed at 1.5 m and never went on to 2.5 m (the sample after
        # the takeover is already on its way down in lockstep, by as much as the load says).
        high = max(-m.z for m in gcs.seen if m.get_type() == "LOCAL_POSITION_NED")
        assert 1.4 < high < 2.0 and abs(down.z) < 0.05
        assert math.hypot(down.x, down.y) < 0.3  # landed where it took off: a landing
    log = (tmp_path / "ctl.log").read_text()
    assert f"controller {name} failed: " in log and "hybrid-bl takes over, land" in log


@pytest.mark.wall  # quadlink up: the host's fixed ports (tests/test_up.py)
def test_the_example_law_flies_the_spiral_through_quadlink_up(tmp_path):
    """What CI asks of the plug-in interface: `quadlink up --controller pd` flies the default
    mission (the spiral, then a landing) to PASS, and the record's plots are its internals."""
    from tests.test_up import up

    proc = up(tmp_path, 42, "--controller", "pd")
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, out
    assert "PASS: 2 items" in out
    x = re.search(r"^x\s+\S+\s+\S+\s+\S+ %\s+\S+\s+\S+\s+(\S+)", out, re.M)
    assert x and float(x.group(1)) < 0.1, out  # RMSE after 5 s; in process 0.05 m
    assert (tmp_path / "up" / "internals.png").stat().st_size > 10_000
    assert not (tmp_path / "up" / "sliding_surfaces.png").exists()
