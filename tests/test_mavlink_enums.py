"""The pure modules' MAVLink numbers (quadlink.common.mavlink_enums) are pymavlink's."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import development as mavlink_dev  # includes common.xml

from quadlink.common import mavlink_codec as codec
from quadlink.common import mavlink_enums as mav
from quadlink.controller import geofence, mission, params_mav

TABLES = ("FAILURE_UNITS", "FAILURE_TYPES")  # by name, as PX4's `failure` command names them
NAMES = sorted(n for n in vars(mav) if n.isupper() and n not in TABLES)


def test_the_module_holds_numbers_only():
    assert NAMES and all(type(getattr(mav, n)) is int for n in NAMES)


def test_the_failure_tables_are_every_failure_unit_and_type_of_common_xml():
    units = {n: v for n, v in vars(mavlink_dev).items() if n.startswith("FAILURE_UNIT_")
             and not n.endswith("ENUM_END")}  # fmt: skip
    assert {f"FAILURE_UNIT_{'SENSOR' if v < 100 else 'SYSTEM'}_{k.upper()}": v
            for k, v in mav.FAILURE_UNITS.items()} == units  # fmt: skip
    types = {n: v for n, v in vars(mavlink_dev).items() if n.startswith("FAILURE_TYPE_")
             and not n.endswith("ENUM_END")}  # fmt: skip
    assert {f"FAILURE_TYPE_{k.upper()}": v for k, v in mav.FAILURE_TYPES.items()} == types


@pytest.mark.parametrize("name", NAMES)
def test_each_number_is_pymavlinks(name):
    assert getattr(mav, name) == getattr(mavlink_dev, name)


def test_the_pure_modules_aliases_are_the_same_numbers():
    """The short names the pure modules use are the enum values, not copies that could drift."""
    pairs = [
        (mission.NAV_WAYPOINT, mavlink_dev.MAV_CMD_NAV_WAYPOINT),
        (mission.NAV_TAKEOFF, mavlink_dev.MAV_CMD_NAV_TAKEOFF),
        (mission.QL_SCENARIO, mavlink_dev.MAV_CMD_USER_1),
        (mission.FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink_dev.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
        (mission.INVALID_PARAM5_X, mavlink_dev.MAV_MISSION_INVALID_PARAM5_X),
        (mission.OPERATION_CANCELLED, mavlink_dev.MAV_MISSION_OPERATION_CANCELLED),
        (geofence.CIRCLE_EXCLUSION, mavlink_dev.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION),
        (geofence.RALLY_POINT, mavlink_dev.MAV_CMD_NAV_RALLY_POINT),
        (params_mav.INT32, mavlink_dev.MAV_PARAM_TYPE_INT32),
        (params_mav.REAL32, mavlink_dev.MAV_PARAM_TYPE_REAL32),
        (codec.MAV_FRAME_BODY_FRD, mavlink_dev.MAV_FRAME_BODY_FRD),
        (codec.MAV_MODE_FLAG_SAFETY_ARMED, mavlink_dev.MAV_MODE_FLAG_SAFETY_ARMED),
    ]
    assert [ours for ours, _ in pairs] == [theirs for _, theirs in pairs]
