"""Where a lockstep period's microseconds go: `quadlink sitl` and `quadlink controller`
(spiral, hybrid-bl, 250 Hz) each under cProfile for one flight, their time grouped by what it
does (plant, sensors, laws, encode, decode, syscalls, waiting for the other process, the rest),
per control period. cProfile slows every Python call, so read the shares, not the sums, and
compare with bench_sitl.py's unprofiled figures.

    python bench/profile_loop.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import os
import pstats
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# (group, pattern on "file:function"), first match wins; waiting is the blocking call itself.
# Generated code (the fast path's per-message payload and decode) is in "<string>".
GROUPS = (
    (
        "start-up (imports, numba's cache), not per period",
        r"importlib|marshal|builtins\.(compile|exec|eval|__build_class__)|_imp\.|"
        r"<frozen|method 'read' of '_io|numba/|llvmlite/|/re/|inspect\.py|posix\.stat|"
        r"open_code|_abc\._abc_",
    ),
    # Polling for the peer's answer (quadlink.common.poll: select, the clock, a yield) is
    # waiting too, awake.
    (
        "wait (select, poll, blocking recv)",
        r"select\.select|method 'recv' of|poll\.py:wait$|sched_yield|:fileno$|perf_counter",
    ),
    ("syscalls (send)", r"method 'send(all|to)?' of"),
    (
        "plant (Eq. 1, RK4 compiled, rotors)",
        r"sitl/(dynamics|integrate|plant|mixing|disturbances|kernel|period|truth)\.py|"
        r"numpy\.array",
    ),
    ("sensors and wire state", r"sitl/sensors\.py|common/frames\.py"),
    ("laws and allocation", r"controller/(laws|flight|allocation|pid|references|kernel)\.py"),
    (
        "encode (fast path, pymavlink pack)",
        r"fastpath\.py:(frame|encode|_crc)$|<string>:payload$|_pack|\bpack\b|mavcrc|x25crc|"
        r"mcrf4xx",
    ),
    (
        "decode (fast path, pymavlink parse)",
        r"fastpath\.py|<string>:decode$|'unpack' of|parse_char|parse_buffer|decode|"
        r"__parse|buf_len|MAVLink_header",
    ),
    ("codec (fields to and from SI)", r"mavlink_codec\.py"),
)


def group_of(key: tuple) -> str:
    filename, _, func = key
    where = f"{filename}:{func}" if filename != "~" else func
    for name, pattern in GROUPS:
        if re.search(pattern, where):
            return name
    return REST


REST = "the rest (Python, bookkeeping)"


def breakdown(path: Path, periods: int) -> tuple[list[tuple[str, float]], list[tuple[str, float]]]:
    """The groups' time per period [us], largest first, and the rest's five largest functions."""
    st = pstats.Stats(str(path))
    totals: dict[str, float] = {}
    rest: list[tuple[str, float]] = []
    for key, (_, _, tottime, _, _) in st.stats.items():  # type: ignore[attr-defined]
        g = group_of(key)
        totals[g] = totals.get(g, 0.0) + tottime
        if g == REST:
            rest.append((f"{Path(key[0]).name}:{key[2]}", tottime / periods * 1e6))
    rest.sort(key=lambda x: -x[1])
    groups = sorted(((g, t / periods * 1e6) for g, t in totals.items()), key=lambda x: -x[1])
    return groups, rest[:5]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds")
    args = ap.parse_args()
    periods = round(args.seconds * 250)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        log = (t / "sitl.log").open("w")
        sitl = subprocess.Popen([sys.executable, "-m", "cProfile", "-o", str(t / "sitl.prof"),
                                 "-m", "quadlink", "sitl", "--port-base", "0"],
                                stdout=subprocess.DEVNULL, stderr=log)  # fmt: skip
        port = None
        for _ in range(200):
            found = re.search(r"listening on tcp://[\d.]+:(\d+)", (t / "sitl.log").read_text())
            if found:
                port = found.group(1)
                break
            time.sleep(0.05)
        assert port is not None, (t / "sitl.log").read_text()
        try:
            subprocess.run([sys.executable, "-m", "cProfile", "-o", str(t / "ctl.prof"), "-m",
                            "quadlink", "controller", "--port-base", port, "--scenario",
                            "spiral", "--controller", "hybrid-bl", "--duration",
                            str(args.seconds)], check=True, capture_output=True,
                           timeout=600, env=dict(os.environ))  # fmt: skip
        finally:
            sitl.send_signal(signal.SIGINT)
            sitl.wait(timeout=20)
            log.close()
        for name, prof in (("sitl", "sitl.prof"), ("controller", "ctl.prof")):
            rows, rest = breakdown(t / prof, periods)
            startup = dict(rows).get(GROUPS[0][0], 0.0) * periods * 1e-6
            rows = [r for r in rows if r[0] != GROUPS[0][0]]
            total = sum(us for _, us in rows)
            print(f"{name}: {total:.0f} us a period under cProfile (start-up {startup:.2f} s "
                  "left out)")  # fmt: skip
            for g, us in rows:
                print(f"  {g:38s} {us:7.1f} us  {100 * us / total:4.1f} %")
            for f, us in rest:
                print(f"    of the rest: {f:40s} {us:7.1f} us")


if __name__ == "__main__":
    main()
