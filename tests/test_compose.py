"""`docker compose up`, really run: the images made here without a registry
(scripts/docker-images: a Debian 12 base by debootstrap, zenohd built from crates.io), the stack
started and used from the host as a user would (a ground station on UDP 14550 reading the
parameters, flying missions/square.plan, a Zenoh client on 7447, MAVSDK on 14540, Foxglove on
8765), faults across containers (the controller crashed and killed, the HIL network cut, the
router restarted), and nothing left behind by `down`.

Docker Compose v2 (`docker compose`) where the machine has it, else v1 (`docker-compose`, all
Debian 12 packages); v1 has no `--wait`, so health is polled with `docker inspect` for both.
The first run builds the images (zenohd's build takes about ten minutes on 2 cores, once per
machine: scripts/docker-images caches it); skipped, saying why, only where `docker info` fails.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.docker_check import WHY_NOT
from tests.vehicle_stack import Gcs

ROOT = Path(__file__).resolve().parents[1]
PROJECT = "quadlink"  # .env's COMPOSE_PROJECT_NAME
SERVICES_UP = ("zenoh", "sitl", "bridge", "controller")


# The first test's setup builds the images: on a fresh machine zenohd's build alone takes ~10 min.
pytestmark = [pytest.mark.docker, pytest.mark.timeout(3600),
              pytest.mark.skipif(WHY_NOT is not None, reason=str(WHY_NOT))]  # fmt: skip


def compose_command() -> list[str]:
    """`docker compose` (v2) if the machine has it, else `docker-compose` (v1)."""
    v2 = subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30)
    return ["docker", "compose"] if v2.returncode == 0 else ["docker-compose"]


class Stack:
    """The compose project in ROOT, driven as a user drives it."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env
        self.cmd = compose_command()

    def run(self, *args: str, timeout: float = 300.0, check: bool = True
            ) -> subprocess.CompletedProcess:  # fmt: skip
        r = subprocess.run([*self.cmd, *args], cwd=ROOT, env=self.env, capture_output=True,
                           text=True, timeout=timeout)  # fmt: skip
        if check and r.returncode != 0:
            raise AssertionError(f"{' '.join(self.cmd)} {' '.join(args)}: {r.stderr[-3000:]}")
        return r

    def container(self, service: str) -> str:
        """The id of the service's (first) container."""
        ids = self.run("ps", "-q", service).stdout.split()
        assert ids, f"no container for {service}"
        return ids[0]

    def inspect(self, service: str) -> dict:
        out = subprocess.run(["docker", "inspect", self.container(service)], check=True,
                             capture_output=True, text=True).stdout  # fmt: skip
        return json.loads(out)[0]

    def wait_healthy(self, services: tuple[str, ...], timeout_s: float = 180.0) -> float:
        """Seconds until every service that has a health check says healthy (and the others
        run)."""
        t0 = time.monotonic()
        while True:
            states = {}
            for s in services:
                st = self.inspect(s)["State"]
                states[s] = st.get("Health", {}).get("Status", st["Status"])
            if all(v in ("healthy", "running") for v in states.values()):
                return time.monotonic() - t0
            if time.monotonic() - t0 > timeout_s:
                logs = self.run("logs", "--tail", "30", check=False).stdout
                raise AssertionError(f"not healthy after {timeout_s} s: {states}\n{logs}")
            time.sleep(1.0)

    def logs(self, service: str) -> str:
        return self.run("logs", "--no-color", service, check=False).stdout

    def recent_logs(self) -> str:
        """The ends of the controller's, simulator's and bridge's logs (for a failure)."""
        return "".join(f"\n--- {s}\n" + self.logs(s)[-3000:] for s in ("controller", "sitl",
                                                                       "bridge"))  # fmt: skip

    @contextlib.contextmanager
    def explained(self, gcs: Gcs | None = None):
        """A failure inside says what the vehicle said and what the containers logged."""
        try:
            yield
        except (AssertionError, TimeoutError) as e:
            texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"] if gcs else []
            raise AssertionError(f"{e}\nvehicle said: {texts[-15:]}{self.recent_logs()}") from e

    def leftovers(self) -> tuple[list[str], list[str]]:
        """The project's containers and networks that still exist."""
        label = f"label=com.docker.compose.project={PROJECT}"
        ps = subprocess.run(["docker", "ps", "-aq", "--filter", label], capture_output=True,
                            text=True).stdout.split()  # fmt: skip
        nets = subprocess.run(["docker", "network", "ls", "-q", "--filter", label],
                              capture_output=True, text=True).stdout.split()  # fmt: skip
        return ps, nets


@pytest.fixture(scope="module")
def stack():
    made = subprocess.run([str(ROOT / "scripts/docker-images")], capture_output=True, text=True,
                          timeout=3600)  # fmt: skip
    assert made.returncode == 0, made.stderr[-3000:]
    env = dict(os.environ)
    env.update(kv.split("=", 1) for kv in made.stdout.split()[-2:])  # QUADLINK_BASE, ZENOH_IMAGE
    s = Stack(env)
    s.run("--profile", "monitor", "down", "--remove-orphans", "-t", "5", check=False)
    t0 = time.monotonic()
    s.run("up", "-d", "--build", *SERVICES_UP, timeout=1800)
    s.healthy_after_s = s.wait_healthy(SERVICES_UP)
    s.up_s = time.monotonic() - t0
    try:
        yield s
    finally:
        s.run("--profile", "monitor", "down", "--remove-orphans", "-t", "5", check=False)


def host_gcs(timeout_s: float = 30.0) -> Gcs:
    """A ground station on the host's UDP 14550, where QGroundControl listens, seeing the
    vehicle the bridge sends to host.docker.internal; like QGroundControl it sends a HEARTBEAT
    every second (a fault test once outlived COM_DL_LOSS_T on the one it had sent)."""
    gcs = Gcs(bind=("0.0.0.0", 14550), keep_alive=True)
    gcs.next("HEARTBEAT", timeout_s, lambda m: m.get_srcSystem() == 1 and m.autopilot == 12)
    return gcs


def test_every_service_is_healthy_runs_as_non_root_and_writes_only_out(stack):
    print(f"\nstack up in {stack.up_s:.1f} s (healthy {stack.healthy_after_s:.1f} s after up)")
    for service in ("sitl", "bridge", "controller"):
        info = stack.inspect(service)
        assert info["State"]["Health"]["Status"] == "healthy", service
        assert info["Config"]["User"] == "quadlink", service
        uid = subprocess.run(["docker", "exec", info["Id"], "id", "-u"], capture_output=True,
                             text=True, check=True).stdout.strip()  # fmt: skip
        assert uid == "1000", service
        diff = subprocess.run(["docker", "diff", info["Id"]], capture_output=True, text=True,
                              check=True).stdout.split("\n")  # fmt: skip
        changed = [line.split(" ", 1)[1] for line in diff if line.strip()]
        assert all(p == "/out" or p.startswith("/out/") for p in changed), (service, changed)
    assert "plant: compiled by numba" in stack.logs("sitl")  # from the image's cache
    assert "hybrid-bl laws: compiled by numba" in stack.logs("controller")
    # The image runs what the tests ran: every package it has at constraints.txt's version.
    # quadlink and the example plug-in law (examples/pd-law) are the project's own.
    freeze = subprocess.run(["docker", "exec", stack.container("sitl"), "python", "-m", "pip",
                             "freeze", "--exclude", "quadlink", "--exclude", "quadlink-pd-law"],
                            capture_output=True, text=True, check=True).stdout.split()  # fmt: skip
    pins = {ln for ln in (ROOT / "constraints.txt").read_text().splitlines() if "==" in ln}
    tools = ("setuptools==", "wheel==", "pip==")  # the image's build tools, not the project's
    assert "numba==" in " ".join(freeze)
    assert {p for p in freeze if not p.startswith(tools)} <= pins
    assert " * Starting: /zenohd" in stack.logs("zenoh")  # the official entrypoint's words


def test_a_ground_station_on_udp_14550_sees_the_vehicle_and_reads_its_parameters(stack):
    gcs = host_gcs()
    try:
        gcs.heartbeat()
        gcs.send(gcs.mav.param_request_list_encode(1, 1))
        first = gcs.next("PARAM_VALUE", 10.0)
        names = {first.param_id}
        while len(names) < first.param_count:
            names.add(gcs.next("PARAM_VALUE", 5.0).param_id)
        assert {"MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "COM_DISARM_PRFLT"} <= names
    finally:
        gcs.sock.close()


def zenoh_client():
    """A Zenoh session as a monitor on the host opens it: a client of the published router."""
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7447"]')
    c.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(c)


def test_a_zenoh_client_on_7447_gets_the_vehicles_state(stack):
    with zenoh_client() as z:
        sub = z.declare_subscriber("quadlink/vehicle0/telemetry/state")
        sample = sub.recv() if hasattr(sub, "recv") else next(iter(sub))
        state = json.loads(sample.payload.to_bytes())
        assert len(state["position_ned"]) == 3


def test_published_ports_listen_on_loopback_and_zenoh_commands_are_refused(stack):
    """7447 and 5760 are published on 127.0.0.1 only; the router (docker/zenohd.json5) gives
    an unauthenticated client's cmd/arm no reply, and the vehicle stays disarmed."""
    for service, port in (("zenoh", "7447"), ("bridge", "5760")):
        bound = stack.inspect(service)["NetworkSettings"]["Ports"][f"{port}/tcp"]
        assert {b["HostIp"] for b in bound} == {"127.0.0.1"}, bound
    gcs = host_gcs()
    try:
        with zenoh_client() as z:
            t0 = time.monotonic()
            got = list(z.get("quadlink/vehicle0/cmd/arm", payload=b'{"arm": true}', timeout=5.0))
            assert got == [] and time.monotonic() - t0 < 4.0  # refused: no reply, at once
        time.sleep(1.0)
        hb = gcs.next("HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1)
        assert not hb.base_mode & 128
    finally:
        gcs.sock.close()


def test_mavsdk_on_14540_sees_the_vehicle(stack):
    run = subprocess.run([sys.executable, str(ROOT / "tests/clients/mavsdk_sees.py"), "14540"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr[-2000:]
    seen = json.loads(run.stdout.splitlines()[-1])
    assert seen["step"] == "seen" and abs(seen["latitude_deg"] - 47.397742) < 1e-3


class Track:
    """Where the vehicle was, as a Zenoh monitor on the host sees it (telemetry/state: the
    vehicle's LOCAL_POSITION_NED through the bridge) [m, NED from home]."""

    def __init__(self) -> None:
        self.points: list[tuple[float, float, float]] = []
        self.z = zenoh_client()
        self.z.declare_subscriber("quadlink/vehicle0/telemetry/state", self._on)

    def _on(self, sample) -> None:
        self.points.append(tuple(json.loads(sample.payload.to_bytes())["position_ned"]))

    def closest(self, ned: tuple[float, float, float]) -> float:
        """The track's closest approach to a point [m]."""
        return min(math.dist(p, ned) for p in self.points)

    def describe(self) -> str:
        """The track's end and its farthest point from home, for a failure's message."""
        if not self.points:
            return "\n--- track: no position seen\n"
        far = max(self.points, key=lambda p: math.hypot(p[0], p[1]))
        end = " ".join(f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})" for p in self.points[-60::5])
        return (
            f"\n--- track: {len(self.points)} positions [m, NED]; farthest from home "
            f"({far[0]:.2f}, {far[1]:.2f}, {far[2]:.2f}); the last, every fifth: {end}\n"
        )

    def close(self) -> None:
        self.z.close()


def square_corners() -> list[tuple[float, float, float]]:
    """missions/square.plan's waypoints, NED from the vehicle's home [m]."""
    from quadlink.common.frames import Home, enu_to_ned
    from quadlink.controller.mission import position
    from quadlink.missions import read_lists

    items = read_lists(ROOT / "missions/square.plan").mission
    return [enu_to_ned(p) for it in items if (p := position(it, Home())) is not None]


def flies_the_square(stack: Stack, run: list[str], env: dict | None = None) -> str:
    """Runs a `mission run` command line of missions/square.plan while a Zenoh monitor watches;
    its output, once it passed and the vehicle went through every corner and landed."""
    track = Track()
    try:
        r = subprocess.run([*run, "--timeout", "150"], capture_output=True, text=True,
                           timeout=300, env=env, cwd=ROOT)  # fmt: skip
    finally:
        track.close()
    if r.returncode != 0:  # where the vehicle went, with what each process said
        raise AssertionError(r.stdout + r.stderr[-2000:] + track.describe() + stack.recent_logs())
    assert "PASS: 6 items" in r.stdout, r.stdout
    for corner in square_corners():
        assert track.closest(corner) < 0.3, (corner, r.stdout)
    assert abs(track.points[-1][2]) < 0.1, track.points[-1]  # on the ground at the end
    return r.stdout


@pytest.mark.slow  # real time: 47 s a flight
@pytest.mark.parametrize("url", ["udpin:0.0.0.0:14550", "tcp:127.0.0.1:5760"])
def test_the_square_is_flown_from_the_host(stack, url):
    # One after the other, as a user flies it twice: the second starts where the first landed.
    run = [sys.executable, "-m", "quadlink", "mission", "run", "missions/square.plan"]
    out = flies_the_square(stack, [*run, "--connect", url, "--tolerance", "0.5"])  # the plan's
    print("\n" + out.strip().splitlines()[-1])


@pytest.mark.slow  # real time: 47 s a flight
def test_the_readmes_compose_run_line_flies_the_square(stack):
    line = next(ln for ln in (ROOT / "README.md").read_text().splitlines()
                if ln.startswith("docker compose run "))  # fmt: skip
    run = [*stack.cmd, *line.split("#")[0].split()[2:]]
    # The third flight in a row.
    print("\n" + flies_the_square(stack, run, stack.env).strip().splitlines()[-1])


def test_foxglove_answers_a_websocket_client_on_8765(stack):
    from tests.vehicle_stack import foxglove_state

    stack.run("--profile", "monitor", "up", "-d", "foxglove", timeout=300)
    stack.wait_healthy(("foxglove",), 60.0)  # listening on 8765
    topics, state = foxglove_state("ws://127.0.0.1:8765")
    assert {"/state", "/pose", "/links"} <= topics, topics
    assert len(state["position_ned"]) == 3


def take_off(gcs: Gcs, alt_m: float = 1.5) -> None:
    """Armed and NAV_TAKEOFF from the host's ground station, until above alt_m."""
    gcs.next("LOCAL_POSITION_NED", 20.0)
    assert gcs.command(400, 1.0).result == 0, gcs.text(lambda m: True, 0)
    assert gcs.command(22).result == 0
    gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -alt_m)


def land(gcs: Gcs) -> None:
    assert gcs.command(21).result == 0  # NAV_LAND
    gcs.next("HEARTBEAT", 60.0, lambda m: m.get_srcSystem() == 1 and not m.base_mode & 128)


def new_process_position(gcs: Gcs, boot_ms: int):
    """The first LOCAL_POSITION_NED of a vehicle process started after one whose clock read
    boot_ms (what the socket still holds of the old one is passed over)."""
    return gcs.next("LOCAL_POSITION_NED", 60.0, lambda m: m.time_boot_ms < boot_ms)


def crash(stack: Stack, service: str) -> float:
    """SIGKILL to the service's process, as the kernel's OOM killer or a segfault ends it
    (`docker kill` is a manual stop to Docker, which no restart policy undoes: tested below);
    once the restart policy has brought it back and it is healthy, when it was killed."""
    before = stack.inspect(service)
    os.kill(before["State"]["Pid"], signal.SIGKILL)
    killed = time.monotonic()
    deadline = time.monotonic() + 60.0
    while stack.inspect(service)["RestartCount"] == before["RestartCount"]:
        assert time.monotonic() < deadline, f"{service} not restarted"
        time.sleep(0.2)
    stack.wait_healthy((service,), 60.0)
    print(f"\n{service} restarted and healthy {time.monotonic() - killed:.1f} s after the kill")
    return killed


def test_the_bridge_crashed_in_flight_is_restarted_and_the_vehicle_flies_on(stack):
    """The bridge holds no flight state: the vehicle hovers on while it is down (its ground
    station silent for less than COM_DL_LOSS_T), and the host's ground station hears it again
    on 14550 once the restart policy has brought the bridge back."""
    gcs = host_gcs()
    try:
        take_off(gcs)
        boot_ms = gcs.next("LOCAL_POSITION_NED").time_boot_ms
        killed = crash(stack, "bridge")
        # Sent after the kill by the vehicle's clock (the socket may still hold older ones).
        after_ms = boot_ms + 1000.0 * (time.monotonic() - killed)
        with stack.explained(gcs):
            p = gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.time_boot_ms > after_ms)
            print(f"telemetry on 14550 {time.monotonic() - killed:.1f} s after the kill")
            assert p.z < -1.0  # still in the air
            assert gcs.next("HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1).base_mode & 128
            land(gcs)
    finally:
        gcs.sock.close()


def test_the_simulator_crashed_in_flight_is_restarted_and_the_vehicle_starts_afresh(stack):
    """The simulator holds the vehicle: killed, the vehicle says its simulator is gone and
    disarms; restarted, the link comes back with a fresh flight on the ground, and it flies."""
    gcs = host_gcs()
    try:
        take_off(gcs)
        since = len(gcs.seen)
        killed = crash(stack, "sitl")
        with stack.explained(gcs):
            assert gcs.text(lambda t: "simulator link lost" in t, since, 30.0)
            assert gcs.text(lambda t: "simulator link back" in t, since, 60.0)
            print(f"simulator link back {time.monotonic() - killed:.1f} s after the kill")
            gcs.next("LOCAL_POSITION_NED", 10.0, lambda m: abs(m.z) < 0.1)
            take_off(gcs)
            land(gcs)
    finally:
        gcs.sock.close()


def test_a_controller_crashed_in_flight_is_restarted_and_flies_again(stack):
    gcs = host_gcs()
    try:
        gcs.heartbeat()
        take_off(gcs)
        boot_ms = gcs.next("LOCAL_POSITION_NED").time_boot_ms
        killed = crash(stack, "controller")
        # The simulator dropped the dead peer (the vehicle fell, motors off) and started a
        # fresh flight for the new one: on the ground, and it flies again.
        first = new_process_position(gcs, boot_ms)
        print(f"\nthe vehicle back on the ground {time.monotonic() - killed:.1f} s after the crash")
        assert abs(first.z) < 0.1, first.z
        take_off(gcs)
        land(gcs)
        boot_ms = gcs.next("LOCAL_POSITION_NED").time_boot_ms
        stack.run("kill", "controller")  # Docker's own kill: a manual stop, not restarted
        time.sleep(3.0)
        assert stack.inspect("controller")["State"]["Status"] == "exited"
        stack.run("start", "controller")
        stack.wait_healthy(("controller",), 60.0)
        new_process_position(gcs, boot_ms)
    finally:
        gcs.sock.close()


def test_the_hil_network_cut_in_flight_is_reported_and_recovered(stack):
    ctl = stack.container("controller")
    net = f"{PROJECT}_hil"
    gcs = host_gcs()
    try:
        gcs.heartbeat()
        take_off(gcs)
        subprocess.run(["docker", "network", "disconnect", net, ctl], check=True, timeout=60)
        cut = time.monotonic()
        # The vehicle: no sensors for SIM_SILENT_S, so the simulator is gone: disarmed, said so,
        # ground stations still served.
        gcs.next("STATUSTEXT", 15.0, lambda m: "simulator link lost" in m.text)
        print(f"\nsimulator link lost {time.monotonic() - cut:.1f} s after the cut")
        gcs.next("HEARTBEAT", 5.0, lambda m: m.get_srcSystem() == 1 and not m.base_mode & 128)
        # The simulator: no answers for actuator_timeout_s, motors off.
        deadline = time.monotonic() + 15.0
        while "actuator timeout" not in stack.logs("sitl"):
            assert time.monotonic() < deadline, stack.logs("sitl")[-2000:]
            time.sleep(0.5)
        subprocess.run(["docker", "network", "connect", net, ctl], check=True, timeout=60)
        joined = time.monotonic()
        with stack.explained(gcs):
            gcs.next("STATUSTEXT", 60.0, lambda m: "simulator link back" in m.text)
            print(f"simulator link back {time.monotonic() - joined:.1f} s after the network was")
            take_off(gcs)
            land(gcs)
    finally:
        subprocess.run(["docker", "network", "connect", net, ctl], capture_output=True,
                       timeout=60)  # fmt: skip
        gcs.sock.close()


def test_monitors_resume_after_the_router_restarts(stack):
    got: list[float] = []
    with zenoh_client() as z:
        z.declare_subscriber("quadlink/vehicle0/telemetry/state",
                             lambda s: got.append(time.monotonic()))  # fmt: skip
        deadline = time.monotonic() + 20.0
        while not got and time.monotonic() < deadline:
            time.sleep(0.1)
        assert got, "no telemetry/state before the restart"
        stack.run("restart", "zenoh", timeout=120)
        restarted = time.monotonic()
        deadline = restarted + 60.0
        while not (got and got[-1] > restarted + 1.0) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert got[-1] > restarted + 1.0, "telemetry/state did not come back"
        print(f"\ntelemetry back {got[-1] - restarted:.1f} s after `restart zenoh` returned")


def test_down_leaves_no_container_or_network_behind(stack):
    stack.run("--profile", "monitor", "down", "--remove-orphans", "-t", "5", timeout=300)
    assert stack.leftovers() == ([], [])
