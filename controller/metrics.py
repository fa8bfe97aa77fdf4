"""Flight metrics, computed from a logged run. Pure (numpy only).

Per axis: settling time to a band (2 % and 5 % of the distance to go), overshoot, steady-state
error, RMSE over the whole run and after the transient; over the run: max tilt, time saturated,
control effort and a chattering index per input.

Definitions (the paper gives none):
- A *segment* starts at t = 0 and at every step of the reference (the take-off staircase) and
  ends at the next step; a segment in which a disturbance starts to act ends there, so settling
  and overshoot describe the undisturbed response the paper's claims are about (a segment that
  starts while a disturbance acts is measured whole, disturbance included). Within a segment the
  distance to go is S = |r(t0) - y(t0)|; a segment is measured on an axis only if S >= 1e-6 and
  that axis' reference stepped at t0 (or t0 = 0); an axis with no measured segment has NaN
  (reported as "-").
- Settling time: the time from the segment start after which |y - r| stays within band * S until
  the segment ends; +inf if it is outside the band at the segment's end (reported as "n/s").
- Overshoot: the largest excursion past the reference, in the direction of travel, in % of S.
- Steady-state error: mean |y - r| over the last second of the run.
- Max disturbed deviation: the largest |y - r| from the disturbance's onset to 5 s after it
  ends; NaN on an axis whose reference steps in that interval (the step is not a deviation).
- RMSE after the transient: over t >= transient_s (default 5 s).
- Control effort: integral of |U_i| dt (N s, N m s). Chattering index: the total variation of U_i
  per second of flight, sum |U_i(k+1) - U_i(k)| / T (N/s, N m/s).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import inf, nan

import numpy as np

AXES = ("x", "y", "z", "psi")


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """Time from t[0] after which |e| <= band to the end of the samples; +inf if the last sample
    is outside the band."""
    outside = np.flatnonzero(np.abs(e) > band)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == len(e) - 1:
        return inf
    return float(t[last + 1] - t[0])


def overshoot_percent(y: np.ndarray, r: np.ndarray, y0: float, S: float) -> float:
    """Largest excursion of y past r in the direction of travel from y0, in % of S (>= 0)."""
    direction = np.sign(r[0] - y0)
    return float(max(0.0, np.max((y - r) * direction)) / S * 100.0)


@dataclass(frozen=True)
class AxisMetrics:
    """Step and tracking metrics of one axis; times in s, errors in m (rad for psi)."""

    settling_2: float
    settling_5: float
    overshoot_pct: float
    steady_state_error: float
    rmse: float
    rmse_after_transient: float
    max_disturbed_deviation: float


@dataclass(frozen=True)
class Metrics:
    """All metrics of one run."""

    axes: dict[str, AxisMetrics]
    max_tilt_deg: float
    time_saturated_s: float
    saturated_fraction: float
    effort: tuple[float, float, float, float]
    chattering: tuple[float, float, float, float]


def _segments(
    t: np.ndarray, jumps: tuple[float, ...], t_dist: float | None
) -> list[tuple[int, int]]:
    """Index ranges [a, b) of the segments (module docstring)."""
    starts = sorted({float(j) for j in jumps if t[0] <= j < t[-1]} | {float(t[0])})
    out = []
    for i, t0 in enumerate(starts):
        t1 = starts[i + 1] if i + 1 < len(starts) else np.inf
        if t_dist is not None and t0 < t_dist < t1:
            t1 = t_dist
        a = int(np.searchsorted(t, t0 - 1e-9))
        b = int(np.searchsorted(t, t1 - 1e-9)) if np.isfinite(t1) else len(t)
        if b - a >= 2:
            out.append((a, b))
    return out


def axis_metrics(
    t: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    jumps: tuple[float, ...],
    t_disturbance: tuple[float, float] | None,
    transient_s: float = 5.0,
    wrap: bool = False,
) -> AxisMetrics:
    """Metrics of one axis (see the module docstring for the definitions)."""
    e = y - r
    if wrap:
        e = np.arctan2(np.sin(e), np.cos(e))
    settle2, settle5, overs = [], [], []
    for a, b in _segments(t, jumps, t_disturbance[0] if t_disturbance else None):
        S = abs(e[a])
        if S < 1e-6 or (a > 0 and r[a] == r[a - 1]):
            continue  # nothing to go, or this axis' reference did not step here
        settle2.append(settling_time(t[a:b], e[a:b], 0.02 * S))
        settle5.append(settling_time(t[a:b], e[a:b], 0.05 * S))
        overs.append(overshoot_percent(r[a:b] + e[a:b], r[a:b], r[a] + e[a], S))
    last_s = t >= t[-1] - 1.0
    after = t >= transient_s
    dev = nan
    if t_disturbance is not None:
        t0, t1 = t_disturbance[0], t_disturbance[1] + 5.0
        inside = (t >= t0) & (t <= t1)
        steps = [i for i in np.searchsorted(t, [j for j in jumps if t0 < j <= t1]) if i > 0]
        if inside.any() and not any(r[i] != r[i - 1] for i in steps if i < len(r)):
            dev = float(np.max(np.abs(e[inside])))
    return AxisMetrics(
        settling_2=max(settle2) if settle2 else nan,
        settling_5=max(settle5) if settle5 else nan,
        overshoot_pct=max(overs) if overs else nan,
        steady_state_error=float(np.mean(np.abs(e[last_s]))),
        rmse=float(np.sqrt(np.mean(e**2))),
        rmse_after_transient=float(np.sqrt(np.mean(e[after] ** 2))) if after.any() else nan,
        max_disturbed_deviation=dev,
    )


def run_metrics(
    t: np.ndarray,
    pos: dict[str, np.ndarray],
    ref: dict[str, np.ndarray],
    phi: np.ndarray,
    theta: np.ndarray,
    U: np.ndarray,
    saturated: np.ndarray,
    dt: float,
    jumps: tuple[float, ...],
    t_disturbance: tuple[float, float] | None,
) -> Metrics:
    """All metrics of a run from its logged columns; U has shape (N, 4), saturated (N,) bool."""
    axes = {a: axis_metrics(t, pos[a], ref[a], jumps, t_disturbance, wrap=a == "psi") for a in AXES}
    tilt = np.degrees(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0)))
    T = len(t) * dt
    effort = tuple(float(v) for v in np.sum(np.abs(U), axis=0) * dt)
    chatter = tuple(float(v) for v in np.sum(np.abs(np.diff(U, axis=0)), axis=0) / T)
    return Metrics(
        axes,
        float(np.max(tilt)),
        float(np.sum(saturated) * dt),
        float(np.mean(saturated)),
        effort,
        chatter,
    )  # type: ignore[arg-type]
