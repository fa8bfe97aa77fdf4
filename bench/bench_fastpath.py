"""The HIL fast path (quadlink.common.fastpath) against pymavlink, in one run: microseconds to
encode and to decode each message that crosses every lockstep period, and the full loop (sitl +
controller processes, spiral, hybrid-bl, lockstep 250 Hz) with the fast path on and off
(QUADLINK_FASTPATH=0 sends and reads everything through pymavlink), alternated so the machine's
drift falls on both alike.

    python bench/bench_fastpath.py [--seconds 10] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import fastpath
from quadlink.common.wire import pack, receiver
from tests.sitl.px4_client import SitlProcess

SAMPLE = {  # one period's messages, with the values of a hover
    "hil_sensor": dict(time_usec=123456789, xacc=0.01, yacc=-0.02, zacc=-9.8, xgyro=0.001,
                       ygyro=0.0, zgyro=-0.002, xmag=0.21, ymag=0.011, zmag=0.43,
                       abs_pressure=955.1, diff_pressure=0.0, pressure_alt=491.0,
                       temperature=12.0, fields_updated=0x1FFF, id=0),
    "odometry": dict(time_usec=123456789, frame_id=1, child_frame_id=8, x=1.0, y=2.0, z=-3.0,
                     q=[1.0, 0.0, 0.0, 0.0], vx=0.1, vy=0.2, vz=0.0, rollspeed=0.0,
                     pitchspeed=0.0, yawspeed=0.0, pose_covariance=[float("nan")] * 21,
                     velocity_covariance=[float("nan")] * 21, reset_counter=0,
                     estimator_type=6, quality=100),
    "hil_actuator_controls": dict(time_usec=123456789, controls=[0.56] * 4 + [0.0] * 12,
                                  mode=129, flags=0),
}  # fmt: skip


def encode_us(name: str, fields: dict, fast: bool, n: int = 20000) -> float:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    cls = getattr(mavlink2, f"MAVLink_{name}_message")
    layout = fastpath.LAYOUTS[name]

    def slow() -> bytes:
        return pack(cls(**fields), mav)

    def quick() -> bytes:
        return layout.frame(fields, 0, 1, 1)

    return min(timeit.repeat(quick if fast else slow, number=n, repeat=3)) / n * 1e6


def decode_us(name: str, fields: dict, fast: bool, n: int = 20000) -> float:
    frame = fastpath.LAYOUTS[name].frame(fields, 0, 1, 1)
    rx = receiver()
    fp = fastpath.Receiver(receiver())

    def slow() -> list:
        return rx.parse_buffer(frame)

    def quick() -> list:
        return fp.parse(frame)

    return min(timeit.repeat(quick if fast else slow, number=n, repeat=3)) / n * 1e6


def full_loop(port: int, seconds: float, fast: bool) -> float:
    """Wall seconds of a controller flight of `seconds` against the simulator at `port`."""
    env = dict(os.environ, QUADLINK_FASTPATH="1" if fast else "0")
    t0 = time.perf_counter()
    cmd = [
        sys.executable,
        "-m",
        "quadlink",
        "controller",
        "--port-base",
        str(port),
        "--scenario",
        "spiral",
        "--controller",
        "hybrid-bl",
        "--duration",
        str(seconds),
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=300, env=env)  # fmt: skip
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds a flight")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    for what, timing in (("encode", encode_us), ("decode", decode_us)):
        for name, fields in SAMPLE.items():
            slow, quick = timing(name, fields, False), timing(name, fields, True)
            print(f"{what} {name:22s} pymavlink {slow:5.2f} us, fast path {quick:5.2f} us "
                  f"({slow / quick:.1f}x)")  # fmt: skip
    ratios: dict[bool, list[float]] = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for fast in (False, True):  # one simulator per flight, its encoder set likewise
                os.environ["QUADLINK_FASTPATH"] = "1" if fast else "0"
                proc = SitlProcess(Path(tmp))
                try:
                    short = full_loop(proc.port, 1.0, fast)
                    long = full_loop(proc.port, 1.0 + args.seconds, fast)
                finally:
                    proc.close()
                ratios[fast].append(args.seconds / (long - short))
    for fast in (False, True):
        r = ratios[fast]
        print(
            f"full loop, fast path {'on ' if fast else 'off'}: "
            + ", ".join(f"{x:.1f}x" for x in r)
            + f" real time (best {max(r):.1f}x)"
        )


if __name__ == "__main__":
    main()
