"""An hour of lockstep flight (tests/soak.py): the default mission back to back, every stream
on, the recorder and a monitor attached. Prints each process's memory and file descriptors at
the start (after a minute of warm-up) and the end, the message rates of the first and last
windows, the missions flown and the record's summary; writes the figure.

    python bench/soak.py [--minutes 60] [--figure docs/figures/soak.png]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.soak import Soak, soak  # noqa: E402

WARM_S = 60.0
SHOWN = ("ATTITUDE", "LOCAL_POSITION_NED", "HIGHRES_IMU", "ODOMETRY", "HEARTBEAT")


def report(s: Soak) -> str:
    first = next((i for i, t in enumerate(s.t) if t >= WARM_S), 0)
    lines = [f"{len(s.missions)} missions, {sum(s.missions)} passed; record: {s.record}", "",
             "| process | RSS after warm-up [MB] | RSS at the end [MB] | fds min-max |",
             "|---|---|---|---|"]  # fmt: skip
    for name, rss in s.rss_mb.items():
        fds = s.fds[name][first:]
        lines.append(f"| {name} | {rss[first]:.1f} | {rss[-1]:.1f} | {min(fds)}-{max(fds)} |")
    lines += ["", "| message | first window [Hz] | last window [Hz] |", "|---|---|---|"]
    for k in SHOWN:
        lines.append(f"| {k} | {s.rates[first].get(k, 0):.1f} | {s.rates[-1].get(k, 0):.1f} |")
    return "\n".join(lines)


def figure(s: Soak, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    minutes = [t / 60.0 for t in s.t]
    for name, rss in s.rss_mb.items():
        axes[0].plot(minutes, rss, label=name)
        axes[1].plot(minutes, s.fds[name], label=name)
    for k in SHOWN:
        axes[2].plot(minutes, [r.get(k, 0.0) for r in s.rates], label=k)
    for ax, title in zip(axes, ("RSS [MB]", "open file descriptors", "messages heard [Hz]"),
                         strict=True):  # fmt: skip
        ax.set(title=title, xlabel="minutes")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--figure", default="docs/figures/soak.png")
    ap.add_argument("--instance", type=int, default=52)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        s = soak(Path(d), args.minutes * 60.0, args.instance, sample_s=10.0)
    print(report(s))
    if s.reasons:
        print("failures:", sorted(set(s.reasons)))
    figure(s, ROOT / args.figure)
    print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
