"""How much link fault the loop survives: the paper's spiral flown in real time through
`quadlink relay` with loss and delay on one link, over a grid.

- HIL link (TCP, the simulator <-> the controller): `quadlink sitl --realtime` and
  `quadlink controller --scenario spiral` (hybrid laws with the boundary layer, 20 s) through a
  TCP relay; loss is what TCP makes of it, a retransmission (bridge.impair), delay each way.
  Measured from the controller's log (its truth columns): the RMSE of the position after the
  first 5 s, the largest error after them, and whether it flew (RMSE after 5 s under 0.10 m:
  the report's spiral target under Table 3; "lost": the vehicle hit the ground or strayed over
  5 m).
- Ground-station link (UDP, the bridge <-> a pymavlink mission runner): `quadlink up
  --no-mission` in real time, its bridge's ground-station endpoint through a UDP relay; the
  default mission (the spiral, then a landing) uploaded and flown by quadlink.mission_runner:
  PASS or the runner's reason, and the time from the upload to the end.

Prints a table per link and writes a figure of each (RMSE or time against loss, one line per
delay). Real time: a HIL cell takes about 25 s, a ground-station cell about a minute; the
default grids (6 x 6 on the HIL link, 4 x 4 on the ground-station link) about 32 minutes.

    python bench/bench_faults.py [--hil-loss ...] [--hil-delay ...] [--gcs-loss ...]
                                 [--gcs-delay ...] [--figure docs/figures/faults.png]
                                 [--replot docs/figures/faults.json]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink.mission_runner import MissionRun  # noqa: E402
from quadlink.up import default_mission  # noqa: E402
from tests.sitl.px4_client import SitlProcess  # noqa: E402
from tests.test_relay import relay, stop  # noqa: E402

SPIRAL_S = 20.0
TARGET_RMSE_M = 0.10  # the report's spiral target with Table 3's disturbances
LOST_M = 5.0


def free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hil_cell(loss: float, delay: float, tmp: Path) -> dict[str, float | str]:
    """The spiral through a TCP relay on the HIL link: its errors from the controller's log."""
    sitl = SitlProcess(tmp, args=("--realtime",))
    lport = free_port(socket.SOCK_STREAM)
    rel = relay(
        tmp, "tcp", lport, sitl.port, "--loss", str(loss), "--delay", str(delay), "--seed", "1"
    )
    log = tmp / "flight.csv"
    try:
        run = subprocess.run([sys.executable, "-m", "quadlink", "controller", "--scenario",
                              "spiral", "--controller", "hybrid-bl", "--duration", str(SPIRAL_S),
                              "--port-base", str(lport), "--instance", "0", "--log", str(log)],
                             capture_output=True, text=True, timeout=SPIRAL_S * 4 + 60)  # fmt: skip
    finally:
        stop(rel)
        sitl.close()
    if run.returncode != 0 or not log.exists():
        return {"rmse": math.nan, "max": math.nan, "verdict": f"exit {run.returncode}"}
    with log.open() as f:
        rows = list(csv.reader(f))
    head, data = rows[0], np.array(rows[1:], float)
    col = {name: i for i, name in enumerate(head)}
    t = data[:, col["t"]]
    p = data[:, [col["x_true"], col["y_true"], col["z_true"]]]
    ref = data[:, [col["x_d"], col["y_d"], col["z_d"]]]
    err = np.linalg.norm(p - ref, axis=1)
    after = t >= 5.0
    rmse = float(np.sqrt(np.mean(err[after] ** 2))) if after.any() else math.nan
    lost = bool(np.any(err[after] > LOST_M) or np.any(p[after, 2] < 0.05))
    verdict = "lost" if lost else "flew" if rmse <= TARGET_RMSE_M else "degraded"
    top = float(err[after].max()) if after.any() else math.nan
    return {"rmse": rmse, "max": top, "verdict": verdict}


def gcs_cell(loss: float, delay: float, tmp: Path, instance: int) -> dict[str, float | str]:
    """The default mission through a UDP relay on the ground-station link."""
    lport, gport = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    cfg = tmp / "up.toml"
    zport = free_port(socket.SOCK_STREAM)
    cfg.write_text(f'[bridge]\ngcs = "127.0.0.1:{lport}"\noffboard = ""\n'
                   f'[zenoh]\nlisten = ["tcp/127.0.0.1:{zport}"]\n')  # fmt: skip
    rel = relay(tmp, "udp", lport, gport, "--loss", str(loss), "--delay", str(delay), "--seed", "1")
    stack = subprocess.Popen([sys.executable, "-m", "quadlink", "up", "--no-mission",
                              "--instance", str(instance), "--config", str(cfg), "--out",
                              str(tmp / "up")], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    run = MissionRun(f"udpin:127.0.0.1:{gport}", say=lambda s: None)
    try:
        if not run.connect(60.0):
            return {"time": math.nan, "verdict": "no vehicle"}
        outcome = run.fly(default_mission(), 180.0, None)
    finally:
        run.close()
        stop(stack)
        stop(rel)
    return {"time": outcome.duration_s,
            "verdict": "PASS" if outcome.ok else f"FAIL: {outcome.reason[:40]}"}  # fmt: skip


def table(title: str, losses, delays, cells, value: str, unit: str) -> str:
    lines = [f"{title}: {value} [{unit}] and verdict; rows loss, columns one-way delay", "",
             "| loss | " + " | ".join(f"{1000 * d:g} ms" for d in delays) + " |",
             "|---|" + "---|" * len(delays)]  # fmt: skip
    for loss in losses:
        row = [f"{cells[loss, d][value]:.3f} {cells[loss, d]['verdict']}" for d in delays]
        lines.append(f"| {100 * loss:g} % | " + " | ".join(row) + " |")
    return "\n".join(lines)


def figure(path: Path, hil_grid, gcs_grid, hil, gcs) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [p for p in (("HIL link: spiral RMSE after 5 s [m]", hil, "rmse", hil_grid),
                          ("ground-station link: mission time [s]", gcs, "time", gcs_grid))
              if p[1]]  # fmt: skip
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for ax, (title, cells, value, (losses, delays)) in zip(axes[0], panels, strict=True):
        for d in delays:
            ok = [x for x in losses if cells[x, d]["verdict"] in ("flew", "degraded", "PASS")]
            line = ax.plot([100 * x for x in ok], [cells[x, d][value] for x in ok], "o-",
                           label=f"{1000 * d:g} ms")[0]  # fmt: skip
            bad = [x for x in losses if x not in ok]  # lost, or the mission failed: a cross
            ax.plot([100 * x for x in bad], [cells[x, d][value] for x in bad], "x",
                    color=line.get_color(), ms=9)  # fmt: skip
        if value == "rmse":
            ax.axhline(TARGET_RMSE_M, color="k", ls="--", lw=0.8, label="target")
            ax.set_yscale("log")
        ax.set(title=f"{title}; x: lost or failed", xlabel="loss [%]")
        ax.legend(title="delay")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    grid = {"hil": ([0.0, 0.01, 0.05, 0.1, 0.2, 0.3], [0.0, 0.005, 0.01, 0.02, 0.04, 0.08]),
            "gcs": ([0.0, 0.1, 0.2, 0.3], [0.0, 0.02, 0.04, 0.08])}  # fmt: skip
    for link, (losses, delays) in grid.items():
        ap.add_argument(f"--{link}-loss", type=float, nargs="*", default=losses)
        ap.add_argument(f"--{link}-delay", type=float, nargs="*", default=delays)
    ap.add_argument("--figure", default="docs/figures/faults.png")
    ap.add_argument("--replot", default=None, metavar="JSON",
                    help="the figure and tables of an earlier run (its cells' .json)")  # fmt: skip
    args = ap.parse_args()
    hil: dict = {}
    gcs: dict = {}
    if args.replot:
        saved = json.loads(Path(args.replot).read_text())
        for link, cells in (("hil", hil), ("gcs", gcs)):
            for c in saved[link]:
                cells[c["loss"], c["delay"]] = c
            setattr(args, f"{link}_loss", sorted({k[0] for k in cells}))
            setattr(args, f"{link}_delay", sorted({k[1] for k in cells}))
    for loss in [] if args.replot else args.hil_loss:
        for delay in args.hil_delay:
            with tempfile.TemporaryDirectory() as d:
                hil[loss, delay] = hil_cell(loss, delay, Path(d))
            print(f"HIL {loss:.2f} {delay:.3f}: {hil[loss, delay]}", flush=True)
    for loss in [] if args.replot else args.gcs_loss:
        for delay in args.gcs_delay:
            with tempfile.TemporaryDirectory() as d:
                gcs[loss, delay] = gcs_cell(loss, delay, Path(d), 49)
            print(f"GCS {loss:.2f} {delay:.3f}: {gcs[loss, delay]}", flush=True)
    if hil:
        print("\n" + table("HIL link (TCP)", args.hil_loss, args.hil_delay, hil, "rmse", "m"))
    if gcs:
        print("\n" + table("ground-station link (UDP)", args.gcs_loss, args.gcs_delay, gcs,
                           "time", "s"))  # fmt: skip
    figure(ROOT / args.figure, (args.hil_loss, args.hil_delay), (args.gcs_loss, args.gcs_delay),
           hil, gcs)  # fmt: skip
    cells = {link: [{"loss": k[0], "delay": k[1], **v} for k, v in c.items()]
             for link, c in (("hil", hil), ("gcs", gcs))}  # fmt: skip
    (ROOT / args.figure).with_suffix(".json").write_text(json.dumps(cells, indent=1))
    print(f"\nfigure: {args.figure}")


if __name__ == "__main__":
    main()
