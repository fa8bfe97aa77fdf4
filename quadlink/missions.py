"""Mission files: QGroundControl `.plan` (JSON) and the MAVLink WPL 110 text format, read into
controller.mission.Item's. Pure.

`.plan`: mission.items of type SimpleItem (command, frame, params [7, null = NaN],
autoContinue); a ComplexItem (survey, corridor scan) is refused. Positions in the global frames
(0, 3, 5, 6) become degE7. Its geoFence (polygons and circles, inclusion or not) and
rallyPoints become the FENCE and RALLY lists as QGroundControl's GeoFenceManager and
RallyPointManager send them: vertices and circles in MAV_FRAME_GLOBAL with the vertex count or
the radius in param1, rally points in GLOBAL_RELATIVE_ALT.
WPL 110: `seq current frame command p1 p2 p3 p4 x y z autocontinue` per line, tab- or
space-separated, after the header line; line 0 is the home position (ArduPilot's convention,
which QGroundControl and MAVProxy write) and is not a mission item.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, NamedTuple

from quadlink.controller.geofence import (
    CIRCLE_EXCLUSION,
    CIRCLE_INCLUSION,
    POLYGON_EXCLUSION,
    POLYGON_INCLUSION,
    RALLY_POINT,
)
from quadlink.controller.mission import (
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    GLOBAL_FRAMES,
    Item,
)


class MissionFileError(ValueError):
    """A mission file that cannot be read; the message names the file and the place."""


class Plan(NamedTuple):
    """A mission file's three lists, as the mission protocol carries them."""

    mission: list[Item]
    fence: list[Item]
    rally: list[Item]


def _deg_e7(lat: Any, lon: Any) -> tuple[int, int]:
    return round(_number(lat) * 1e7), round(_number(lon) * 1e7)


# What a malformed value raises on the way to an Item: each is said as a MissionFileError.
BAD = (AttributeError, IndexError, KeyError, OverflowError, TypeError, ValueError)


def _list(doc: Any, key: str, name: str) -> list:
    """doc[key] as a list: [] when absent or null; MissionFileError when not a list."""
    v = doc.get(key) if isinstance(doc, dict) else None
    if v is None:
        return []
    if not isinstance(v, list):
        raise MissionFileError(f"{name}: {key} is a {type(v).__name__}, not a list")
    return v


def _section(doc: dict, key: str, name: str) -> dict:
    """doc[key] as a table: {} when absent or null; MissionFileError when not one."""
    v = doc.get(key)
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise MissionFileError(f"{name}: {key} is a {type(v).__name__}, not an object")
    return v


def _fence(doc: dict, name: str) -> list[Item]:
    fence = _section(doc, "geoFence", name)
    items = []
    for k, poly in enumerate(_list(fence, "polygons", name)):
        try:
            cmd = POLYGON_INCLUSION if poly.get("inclusion", True) else POLYGON_EXCLUSION
            pts = poly["polygon"]
            items += [Item(FRAME_GLOBAL, cmd, 1, float(len(pts)), x=x, y=y)
                      for x, y in (_deg_e7(*p[:2]) for p in pts)]  # fmt: skip
        except BAD as e:
            raise MissionFileError(f"{name}: geoFence polygon {k}: {e!r}") from None
    for k, c in enumerate(_list(fence, "circles", name)):
        try:
            cmd = CIRCLE_INCLUSION if c.get("inclusion", True) else CIRCLE_EXCLUSION
            x, y = _deg_e7(*c["circle"]["center"][:2])
            items.append(Item(FRAME_GLOBAL, cmd, 1, _number(c["circle"]["radius"]), x=x, y=y))
        except BAD as e:
            raise MissionFileError(f"{name}: geoFence circle {k}: {e!r}") from None
    return items


def _rally(doc: dict, name: str) -> list[Item]:
    items = []
    for k, p in enumerate(_list(_section(doc, "rallyPoints", name), "points", name)):
        try:
            x, y = _deg_e7(*p[:2])
            items.append(Item(FRAME_GLOBAL_RELATIVE_ALT, RALLY_POINT, 1, x=x, y=y,
                              z=_number(p[2])))  # fmt: skip
        except BAD as e:
            raise MissionFileError(f"{name}: rally point {k}: {e!r}") from None
    return items


def _item(frame: int, command: int, params: list[float], autocontinue: int) -> Item:
    """The item as MISSION_ITEM_INT carries it; ValueError for what it cannot carry (a frame
    beyond uint8, a command beyond uint16, a latitude beyond 90 deg or a longitude beyond 180,
    a local x or y beyond int32, an infinite parameter)."""
    x, y = params[4], params[5]
    if not (0 <= frame <= 255 and 0 <= command <= 65535):
        raise ValueError(f"frame {frame} or command {command} out of range")
    if any(math.isinf(v) for v in params):
        raise ValueError(f"an infinite parameter in {params}")
    if frame in GLOBAL_FRAMES:
        if not (abs(x) <= 90.0 and abs(y) <= 180.0):
            raise ValueError(f"latitude {x} or longitude {y} out of range")
        x_i, y_i = round(x * 1e7), round(y * 1e7)
    else:
        if not (abs(x) < 2**31 and abs(y) < 2**31):
            raise ValueError(f"x {x} or y {y} beyond int32")
        x_i, y_i = round(x), round(y)
    return Item(frame, command, int(bool(autocontinue)), *params[:4], x_i, y_i, params[6])


def _number(v: Any) -> float:
    """A .plan number: null is NaN (QGroundControl's "not set"); an infinite one is refused."""
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise TypeError(v)
    if math.isinf(v):
        raise ValueError(f"{v} is not a finite number")
    return float(v)


def read_plan(text: str, name: str = "plan") -> list[Item]:
    """The mission items of a QGroundControl .plan document."""
    return read_plan_lists(text, name).mission


def read_plan_lists(text: str, name: str = "plan") -> Plan:
    """The mission, fence and rally lists of a QGroundControl .plan document."""
    try:
        doc = json.loads(text)
        raw = doc["mission"]["items"]
    except (ValueError, KeyError, TypeError, RecursionError) as e:
        raise MissionFileError(f"{name}: not a QGroundControl plan ({e})") from None
    if not isinstance(raw, list):
        raise MissionFileError(f"{name}: mission.items is a {type(raw).__name__}, not a list")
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
        except BAD as e:
            raise MissionFileError(f"{name}: item {i}: {e!r}") from None
    return Plan(items, _fence(doc, name), _rally(doc, name))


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
            item = _item(frame, command, params, autocontinue)
        except ValueError as e:
            raise MissionFileError(f"{name}: line {n}: {e}") from None
        if n == 2:
            continue  # line 0 of the list: home
        items.append(item)
    return items


def read_mission(path: Path) -> list[Item]:
    """A .plan or WPL 110 file's mission items (by content: a plan is JSON)."""
    return read_lists(path).mission


def read_lists(path: Path) -> Plan:
    """A .plan file's mission, fence and rally lists, or a WPL 110 file's mission."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise MissionFileError(f"{path}: {e.strerror}") from None
    if text.lstrip().startswith("{"):
        return read_plan_lists(text, str(path))
    return Plan(read_wpl(text, str(path)), [], [])
