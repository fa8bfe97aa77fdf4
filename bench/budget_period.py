"""Where one lockstep period's microseconds go, timed directly (no profiler in the way): the
simulator's own work between an answer in and the next sensors out, the controller's between
the sensors in and its answer out, and the loopback hop between them. The full loop's period is
about their sum (the two processes take turns); bench_sitl.py measures that loop itself.

- simulator: a real sitl Session (default config, ODOMETRY every period as `quadlink
  controller` asks, the vehicle in the air) on a TCP loopback connection: the answer parsed and
  applied, the plant stepped with the truth and readings of its end (sitl.period), and the next
  sensors (message fields, frames, the send).
- controller: the sensors that Session sends, parsed as quadlink.controller.hil does, the state
  taken from ODOMETRY, the spiral's reference, the hybrid-bl laws and allocation, the answer's
  frame and its send.
- hop: two processes playing ping-pong over TCP loopback with quadlink.common.poll's Poller
  (the spin of [sitl] spin_us) and asleep in select().

Each figure is the median over --repeat rounds of the mean over --n periods, on one CPU, first
with the other CPU idle, then with it kept busy (in the loop the other process always works or
polls beside the one that works).

    python bench/budget_period.py [--n 5000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import select
import socket
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink.common import fastpath
from quadlink.common import mavlink_codec as codec
from quadlink.common.faults import FaultLog
from quadlink.common.poll import Poller
from quadlink.config import Config
from quadlink.controller.flight import VEHICLE_LAWS, control_init, control_step, make_laws
from quadlink.controller.hil import GroundTruth
from quadlink.sitl import kernel
from quadlink.sitl.dynamics import State
from quadlink.sitl.server import MSG_HIL_STATE_QUATERNION, MSG_ODOMETRY, Flight, Session, TcpLink


def tcp_pair() -> tuple[socket.socket, socket.socket]:
    """Both ends of one TCP loopback connection, TCP_NODELAY as the HIL link has it."""
    srv = socket.create_server(("127.0.0.1", 0))
    a = socket.create_connection(srv.getsockname())
    b, _ = srv.accept()
    srv.close()
    for s in (a, b):
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return a, b


def mean_us(fn: Callable[[], object], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def simulator_parts(cfg: Config, n: int) -> dict[str, float]:
    """The simulator's work per period, part by part [us]."""
    sim_end, ctl_end = tcp_pair()
    ctl_end.setblocking(False)
    hover = (cfg.plant.m * cfg.plant.g / (4 * cfg.plant.kb)) ** 0.5 / cfg.rotor.omega_max
    s = Session(TcpLink(sim_end), Flight(s=State(0.0, 0.0, 1000.0)), cfg,
                FaultLog(log=logging.getLogger("bench")), lambda: False)  # fmt: skip
    s.intervals_us[MSG_ODOMETRY], s.intervals_us[MSG_HIL_STATE_QUATERNION] = 4000, -1
    mav = fastpath.mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    u = (min(1.0, hover),) * 4
    answer = fastpath.encode("hil_actuator_controls", codec.actuator_controls(0, u, True), mav)

    def drain() -> None:  # what one send put there is there once sendall returns
        with contextlib.suppress(BlockingIOError):
            ctl_end.recv(1 << 16)

    def answer_in() -> None:
        for m in s.rx.parse(answer):
            s.apply(m)

    def sensors() -> None:
        s.next_us.pop(MSG_ODOMETRY, None)  # due again at the same time: every period's burst
        s.send_sensors()
        drain()

    s.step()
    assert s.sensed is not None, "the period in the air is flown by sitl.period"
    _, _, w, readings = s.sensed
    fields = (codec.hil_sensor(0, readings), codec.odometry(0, w))
    frames = fastpath.encode("hil_sensor", fields[0], s.mav) + fastpath.encode(
        "odometry", fields[1], s.mav
    )

    def frames_of() -> bytes:
        return fastpath.encode("hil_sensor", fields[0], mav) + fastpath.encode(
            "odometry", fields[1], mav
        )

    def send() -> None:
        sim_end.sendall(frames)
        drain()

    parts = {
        "answer parsed and applied": mean_us(answer_in, n),
        "plant stepped, its end's truth and readings (sitl.period)": mean_us(s.step, n),
        "sensors out, in all": mean_us(sensors, n),
        "  message fields (HIL_SENSOR, ODOMETRY)": mean_us(
            lambda: (codec.hil_sensor(0, readings), codec.odometry(0, w)), n
        ),
        "  frames (2, fast path)": mean_us(frames_of, n),
        "  the send (and the peer's drain)": mean_us(send, n),
    }
    sim_end.close()
    ctl_end.close()
    return parts


def controller_parts(cfg: Config, n: int) -> tuple[dict[str, float], dict[str, float]]:
    """The controller's work per period, part by part, and the parts run in sequence as one
    period, back to back and after a pause [us]."""
    sim_end, ctl_end = tcp_pair()
    s = Session(TcpLink(sim_end), Flight(s=State(0.0, 0.0, 5.0)), cfg,
                FaultLog(log=logging.getLogger("bench")), lambda: False)  # fmt: skip
    s.intervals_us[MSG_ODOMETRY], s.intervals_us[MSG_HIL_STATE_QUATERNION] = 4000, -1
    for _ in range(3):  # past the first period's HIL_GPS and SYSTEM_TIME: a typical burst
        s.step()
        s.send_sensors()
        time.sleep(0.01)
        burst = ctl_end.recv(1 << 16)
    mav = fastpath.mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    rx = fastpath.Receiver(mav)
    msgs = rx.parse(burst)
    assert [m.get_type() for m in msgs] == ["HIL_SENSOR", "ODOMETRY"], msgs
    source = GroundTruth("odometry", cfg.sitl.home)

    def state() -> tuple[float, ...]:
        for m in msgs:
            source.on_message(m)
        return source.state_for(msgs[0].time_usec)  # type: ignore[return-value]

    traj, _, _ = cfg.scenario("spiral")
    laws = make_laws(VEHICLE_LAWS, cfg.nominal, cfg.gains, cfg.pid, cfg.rotor)
    st, ref = state(), traj.r(1.0)
    c = control_init(laws, st, ref)
    u = (0.5,) * 4
    sim_end.setblocking(False)

    def send() -> None:
        ctl_end.sendall(fastpath.encode("hil_actuator_controls",
                                        codec.actuator_controls(0, u, True), mav))  # fmt: skip
        with contextlib.suppress(BlockingIOError):
            sim_end.recv(1 << 16)

    parts = {
        "sensors parsed (HIL_SENSOR, ODOMETRY)": mean_us(lambda: rx.parse(burst), n),
        "state from ODOMETRY": mean_us(state, n),
        "reference (spiral)": mean_us(lambda: traj.r(1.0), n),
        f"laws and allocation ({VEHICLE_LAWS})": mean_us(
            lambda: control_step(laws, st, ref, c, 0.004), n
        ),
        "answer framed and sent": mean_us(send, n),
    }

    def period() -> None:
        for m in rx.parse(burst):
            source.on_message(m)
        control_step(laws, source.state_for(msgs[0].time_usec), traj.r(1.0), c, 0.004)
        send()

    def after(pause: Callable[[], object]) -> float:
        """period() timed alone, each after pause() (what the loop does between periods)."""
        total = 0.0
        for _ in range(n // 5):
            pause()
            t0 = time.perf_counter()
            period()
            total += time.perf_counter() - t0
        return total / (n // 5) * 1e6

    def poll_200us() -> None:
        end = time.perf_counter() + 200e-6
        while time.perf_counter() < end:
            select.select([ctl_end], [], [], 0.0)

    whole = {
        "in sequence, back to back": mean_us(period, n),
        "after 200 us of polling (select, zero timeout)": after(poll_200us),
        "after a 200 us sleep": after(lambda: time.sleep(200e-6)),
    }
    sim_end.close()
    ctl_end.close()
    return parts, whole


def hop_round_trip(spin_s: float, n: int) -> tuple[float, float]:
    """p50 and p99 [us] of a 300-byte ping and a 40-byte pong between two processes."""
    a, b = tcp_pair()
    pid = os.fork()
    if pid == 0:  # the pong side
        a.close()
        poller = Poller(spin_s)
        for _ in range(n):
            poller.wait([b], 2.0)
            b.recv(1 << 16)
            b.sendall(bytes(40))
        os._exit(0)
    b.close()
    poller, rt = Poller(spin_s), []
    for _ in range(n):
        t0 = time.perf_counter()
        a.sendall(bytes(300))
        poller.wait([a], 2.0)
        a.recv(1 << 16)
        rt.append((time.perf_counter() - t0) * 1e6)
    os.waitpid(pid, 0)
    a.close()
    rt.sort()
    return rt[n // 2], rt[int(n * 0.99)]


def busy_neighbour(cpu: int) -> int:
    """A process that keeps `cpu` busy (as the other side of the loop does while it works or
    polls) until killed; its pid."""
    pid = os.fork()
    if pid == 0:
        os.sched_setaffinity(0, {cpu})
        while True:
            pass
    return pid


def budget(cfg: Config, n: int, repeat: int) -> dict[str, float]:
    """Every part's median over `repeat` rounds [us], and each process's sum."""
    rounds: dict[str, list[float]] = {}
    for _ in range(repeat):
        ctl, whole = controller_parts(cfg, n)
        for group, parts in (("simulator", simulator_parts(cfg, n)), ("controller", ctl),
                             ("controller period", whole)):  # fmt: skip
            for k, v in parts.items():
                rounds.setdefault(f"{group}: {k}", []).append(v)
    med = {k: statistics.median(v) for k, v in rounds.items()}
    # The simulator's parts of "sensors out" are inside it: only its top-level lines add up.
    med["simulator, in all"] = sum(
        v for k, v in med.items()
        if k.startswith("simulator: ") and not k.startswith("simulator:   "))  # fmt: skip
    med["controller, in all"] = sum(v for k, v in med.items() if k.startswith("controller: "))
    return med


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5000, help="periods timed per round")
    ap.add_argument("--repeat", type=int, default=5, help="rounds (the median is printed)")
    args = ap.parse_args()
    print("plant:", kernel.warm())
    cfg = Config()
    cpus = sorted(os.sched_getaffinity(0))
    # The parts on one CPU, first with the others idle, then with one of them busy: on these
    # virtual machines a CPU's work slows when its neighbour runs, and in the loop it always
    # does (the other process works or polls).
    os.sched_setaffinity(0, {cpus[0]})
    idle = budget(cfg, args.n, args.repeat)
    busy: dict[str, float] = {}
    if len(cpus) > 1:
        pid = busy_neighbour(cpus[1])
        try:
            busy = budget(cfg, args.n, args.repeat)
        finally:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
    os.sched_setaffinity(0, set(cpus))
    spin = cfg.sitl.spin_us * 1e-6
    hops = {}
    for name, s in ((f"spin {cfg.sitl.spin_us:g} us", spin), ("asleep", 0.0)):
        p50s, p99s = zip(*(hop_round_trip(s, args.n) for _ in range(args.repeat)), strict=True)
        hops[f"hop round trip, {name}, p50"] = statistics.median(p50s)
        hops[f"hop round trip, {name}, p99"] = statistics.median(p99s)
    print(f"{'[us]':<66} {'idle':>8} {'busy':>8}   (the other CPU)")
    for k, v in idle.items():
        print(f"{k:<66} {v:8.1f} {busy.get(k, float('nan')):8.1f}")
    for k, v in hops.items():
        print(f"{k:<66} {v:8.1f}")
    hop = hops[f"hop round trip, spin {cfg.sitl.spin_us:g} us, p50"]
    for name, med in (("idle", idle), ("busy", busy)):
        if med:
            period = med["simulator, in all"] + med["controller, in all"] + hop
            print(f"period = simulator + controller + hop p50, the other CPU {name}: "
                  f"{period:.1f} us, so at most {cfg.sim.control_dt_us / period:.1f}x real "
                  "time")  # fmt: skip


if __name__ == "__main__":
    main()
