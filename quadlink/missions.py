"""Mission files: QGroundControl `.plan` (JSON) and the MAVLink WPL 110 text format, read into
controller.mission.Item's. Pure.

`.plan`: mission.items of type SimpleItem (command, frame, params [7, null = NaN],
autoContinue); a ComplexItem (survey, corridor scan) is refused. Positions in the global frames
(0, 3, 5, 6) become degE7. WPL 110: `seq current frame command p1 p2 p3 p4 x y z autocontinue`
per line, tab- or space-separated, after the header line; line 0 is the home position
(ArduPilot's convention, which QGroundControl and MAVProxy write) and is not a mission item.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from quadlink.controller.mission import GLOBAL_FRAMES, Item


class MissionFileError(ValueError):
    """A mission file that cannot be read; the message names the file and the place."""


def _item(frame: int, command: int, params: list[float], autocontinue: int) -> Item:
    x, y = params[4], params[5]
    if frame in GLOBAL_FRAMES:
        x_i, y_i = round(x * 1e7), round(y * 1e7)
    else:
        x_i, y_i = round(x), round(y)
    return Item(frame, command, autocontinue, *params[:4], x_i, y_i, params[6])


def _number(v: Any) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise TypeError(v)
    return float(v)


def read_plan(text: str, name: str = "plan") -> list[Item]:
    """The items of a QGroundControl .plan document."""
    try:
        doc = json.loads(text)
        raw = doc["mission"]["items"]
    except (ValueError, KeyError, TypeError) as e:
        raise MissionFileError(f"{name}: not a QGroundControl plan ({e})") from None
    items = []
    for i, it in enumerate(raw):
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            kind = it.get("type") if isinstance(it, dict) else type(it).__name__
            raise MissionFileError(f"{name}: item {i} is a {kind}; only SimpleItem is flown")
        try:
            params = [_number(p) for p in it["params"]]
            if len(params) != 7:
                raise ValueError(f"{len(params)} params")
            items.append(_item(int(it["frame"]), int(it["command"]), params,
                               int(bool(it.get("autoContinue", True)))))  # fmt: skip
        except (KeyError, TypeError, ValueError) as e:
            raise MissionFileError(f"{name}: item {i}: {e!r}") from None
    return items


def read_wpl(text: str, name: str = "waypoints") -> list[Item]:
    """The items of a WPL 110 file (without line 0, the home position)."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines or not lines[0].startswith("QGC WPL 110"):
        raise MissionFileError(f"{name}: the first line must be 'QGC WPL 110'")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        cols = line.split()
        if len(cols) != 12:
            raise MissionFileError(f"{name}: line {n}: 12 columns expected, {len(cols)} found")
        try:
            frame, command = int(cols[2]), int(cols[3])
            params = [float(c) for c in cols[4:11]]
            autocontinue = int(cols[11])
        except ValueError as e:
            raise MissionFileError(f"{name}: line {n}: {e}") from None
        if n == 2:
            continue  # line 0 of the list: home
        items.append(_item(frame, command, params, autocontinue))
    return items


def read_mission(path: Path) -> list[Item]:
    """A .plan or WPL 110 file's items (by content: a plan is JSON)."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise MissionFileError(f"{path}: {e.strerror}") from None
    if text.lstrip().startswith("{"):
        return read_plan(text, str(path))
    return read_wpl(text, str(path))
