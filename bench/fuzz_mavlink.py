"""The long fuzz run (issue 24): atheris, coverage-guided, over the vehicle's ground-station
input as the vehicle process handles it (the link's parser, the signing check, every message
handler, then its telemetry), in process. tests/test_fuzz.py is the short run, in the suite.

    .venv/bin/pip install -e '.[fuzz]'          # atheris 3.0.0, the newest for CPython 3.11
    .venv/bin/python bench/fuzz_mavlink.py --seconds 300 [--signing]

A crash is any exception that escapes, and any handler's "internal error" (each catches its own
and says so: that is a bug found). Seeds: one frame of every message of the dialect with a
zero payload and a correct CRC (random bytes mostly die at the CRC), and every frame a ground
station sent the vehicle in a real flight (`quadlink up --fast`'s mission, from its record:
the mission upload, the commands, the heartbeats; --no-flight leaves them out), in a corpus
directory that atheris grows. Prints the inputs run, their rate, the coverage atheris reached
(its last "cov:" and "ft:" counts), the peak memory, and the crashes.
"""

from __future__ import annotations

import argparse
import re
import resource
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def seeds(corpus: Path) -> int:
    from pymavlink.dialects.v20 import development as dialect

    corpus.mkdir(parents=True, exist_ok=True)
    n = 0
    for msgid, cls in sorted(dialect.mavlink_map.items()):
        payload = bytes(cls.unpacker.size)
        head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 255, 190, msgid & 0xFFFF,
                           msgid >> 16)  # fmt: skip
        crc = dialect.x25crc(head[1:] + payload)
        crc.accumulate(bytes([cls.crc_extra]))
        (corpus / f"seed_{msgid}").write_bytes(head + payload + struct.pack("<H", crc.crc))
        n += 1
    return n


def target(signing: bool):  # the harness atheris runs; imports instrumented
    import atheris

    with atheris.instrument_imports(include=["quadlink", "pymavlink"]):
        from quadlink.common import signing as sg
        from quadlink.config import Config
        from quadlink.controller import modes, receiver
        from quadlink.controller.flight import make_laws
        from quadlink.controller.hil import GroundTruth
        from quadlink.controller.references import fixed_point
        from quadlink.controller.vehicle import VehicleLink, VehicleProcess

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    cfg = Config()
    laws = make_laws("hybrid-bl", cfg.nominal, cfg.gains, cfg.pid, cfg.rotor)
    key = sg.Signing(bytes(range(32)), sg.ticks(time.time())) if signing else None
    vlink = VehicleLink(sink.getsockname(), 1, key)
    vp = VehicleProcess(None, vlink, laws, "spiral", cfg, cfg.sim.control_dt_us,
                        cfg.sitl.home, GroundTruth("odometry", cfg.sitl.home))  # fmt: skip
    say = vp.statustext

    def statustext(severity: int, text: str) -> None:
        if text.startswith("internal error"):
            raise RuntimeError(text)
        say(severity, text)

    vp.statustext = statustext  # type: ignore[method-assign]
    hover = (0.0, 0.0, 5.0) + (0.0,) * 9

    def one(data: bytes) -> None:
        vp.s, vp.t = hover, 1.0
        vp.v = modes.Vehicle(armed=True, landed=False, trajectory=fixed_point(0.0, 0.0, 5.0, 0.0))
        vlink.rx = type(vlink.rx)(None)
        vlink.rx.robust_parsing = True
        msgs = []
        for m in vlink.rx.parse_buffer(data) or []:
            if m.get_type() == "BAD_DATA":
                continue
            frame = bytes(m.get_msgbuf())
            b = m.get_msgbuf()
            sysid, compid = (b[5], b[6]) if b[0] == 0xFD else (b[3], b[4])
            if vlink.signing.check(frame, m.get_msgId(), sysid, compid) is None:
                msgs.append(m)
        receiver.on_gcs(vp, msgs)
        vp.telemetry()
        vp.mission.poll()
        while True:  # what the vehicle said: drained, so its socket never fills
            try:
                sink.recv(65536)
            except BlockingIOError:
                break

    return one


def flight_seeds(corpus: Path, instance: int = 54) -> int:
    """Every frame the ground stations sent the vehicle in `quadlink up --fast`'s default
    mission, from its record, one seed each."""
    from quadlink.bridge.record import read_frames

    with tempfile.TemporaryDirectory() as d:
        cfg = Path(d) / "up.toml"
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        cfg.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n')
        run = subprocess.run([sys.executable, "-m", "quadlink", "up", "--fast", "--instance",
                              str(instance), "--config", str(cfg), "--out", f"{d}/up"],
                             capture_output=True, text=True, timeout=300, cwd=ROOT)  # fmt: skip
        if run.returncode != 0:
            raise RuntimeError(f"the seed flight failed: {run.stdout[-2000:]}")
        n = 0
        for _topic, _t, m in read_frames(
            Path(d) / "up" / "flight.mcap", lambda t: "/mavlink_raw/" in t and "/vehicle/" not in t
        ):
            (corpus / f"flight_{n}").write_bytes(bytes(m.get_msgbuf()))
            n += 1
    return n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=int, default=300)
    ap.add_argument("--signing", action="store_true", help="the vehicle with a signing key")
    ap.add_argument("--corpus", default=None, help="corpus directory (default: a temporary one)")
    ap.add_argument("--no-flight", action="store_true", help="no seeds from a real flight")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args, rest = ap.parse_known_args()
    if args.child:
        import atheris

        one = target(args.signing)
        atheris.Setup([sys.argv[0], *rest], one)
        atheris.Fuzz()
        return 0
    corpus = Path(args.corpus or tempfile.mkdtemp(prefix="quadlink-fuzz-"))
    n = seeds(corpus)
    flown = 0 if args.no_flight else flight_seeds(corpus)
    t0 = time.monotonic()
    cmd = [sys.executable, __file__, "--child", *(["--signing"] if args.signing else []),
           str(corpus), f"-max_total_time={args.seconds}", "-max_len=300",
           "-print_final_stats=1", f"-artifact_prefix={corpus}/crash-"]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.monotonic() - t0
    log = run.stderr
    execs = re.findall(r"stat::number_of_executed_units:\s*(\d+)", log)
    cov = re.findall(r"cov: (\d+) ft: (\d+)", log)
    peak = re.findall(r"stat::peak_rss_mb:\s*(\d+)", log)
    crashes = sorted(p.name for p in corpus.glob("crash-*"))
    print(f"fuzz_mavlink: {'signing vehicle' if args.signing else 'vehicle'}, {n} seeds and "
          f"{flown} frames of a flight, {wall:.0f} s")  # fmt: skip
    print(f"inputs run {execs[-1] if execs else '?'} "
          f"({int(execs[-1]) / wall:.0f}/s)" if execs else "inputs run ?")  # fmt: skip
    print(f"coverage: cov {cov[-1][0]} ft {cov[-1][1]}" if cov else "coverage: ?")
    print(f"peak RSS {peak[-1] if peak else '?'} MB (this process "
          f"{resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss // 1024} MB)")  # fmt: skip
    print(f"crashes {len(crashes)}: {crashes}" if crashes else "crashes 0, hangs 0")
    if run.returncode not in (0,) and not crashes:
        print(log[-3000:])
    return 0 if not crashes else 1


if __name__ == "__main__":
    sys.exit(main())
