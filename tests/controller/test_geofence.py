"""The geofence as PX4 decides it, and the fence and rally lists checked as uploaded: inside an
inclusion zone (if any) and outside every exclusion zone, under the GF_MAX_* limits; a list the
vehicle cannot enforce is refused with the code of its fault."""

from __future__ import annotations

import math

import pytest

from quadlink.controller import geofence as gf
from quadlink.controller import mission as ms
from tests.controller.test_mission import HOME, at

SQUARE = gf.Zone(True, ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)))
HOLE = gf.Zone(False, centre=(5.0, 0.0), radius=2.0)
# An L: the square's north-east quarter cut away (a concave polygon).
ELL = gf.Zone(True, ((-10.0, -10.0), (10.0, -10.0), (10.0, 0.0), (0.0, 0.0), (0.0, 10.0),
                     (-10.0, 10.0)))  # fmt: skip


def polygon(command: int, *xy: tuple[float, float]) -> list[ms.Item]:
    return [at(x, y, 0.0, command, param1=len(xy)) for x, y in xy]


def test_inside_an_inclusion_and_outside_every_exclusion_is_inside():
    f = gf.Fence((SQUARE, HOLE))
    assert gf.allows(f, (0.0, 0.0, 3.0))
    assert not gf.allows(f, (5.0, 0.5, 3.0))  # in the hole
    assert not gf.allows(f, (12.0, 0.0, 3.0))  # outside the square
    ell = gf.Fence((ELL,))
    assert not gf.allows(ell, (5.0, 5.0, 1.0))  # the L's missing quarter
    assert gf.allows(ell, (-5.0, 5.0, 1.0)) and gf.allows(ell, (5.0, -5.0, 1.0))
    # Two inclusions are their union; exclusions alone leave everything else open.
    east = gf.Zone(True, centre=(30.0, 0.0), radius=5.0)
    assert gf.allows(gf.Fence((SQUARE, east)), (32.0, 0.0, 1.0))
    assert gf.allows(gf.Fence((HOLE,)), (500.0, 0.0, 1.0))
    assert gf.allows(gf.Fence(), (1e4, 1e4, 1e3))  # no fence at all


def test_the_gf_max_limits_apply_on_top_of_the_zones():
    f = gf.Fence((SQUARE,), max_hor_m=8.0, max_ver_m=10.0)
    assert gf.allows(f, (5.0, 5.0, 9.0))
    assert not gf.allows(f, (7.0, 7.0, 1.0))  # 9.9 m from home: in the square, past 8 m
    assert not gf.allows(f, (0.0, 0.0, 10.5))
    assert gf.clamp(f, (6.0, 8.0, 12.0)) == pytest.approx((4.8, 6.4, 10.0))
    assert gf.clamp(gf.Fence(), (6.0, 8.0, 12.0)) == (6.0, 8.0, 12.0)


def test_a_breach_is_past_the_margin_of_the_boundary_crossed():
    f = gf.Fence((SQUARE, HOLE), max_hor_m=0.0)
    assert not gf.breached(f, (10.3, 0.0, 1.0))  # 0.3 m out: within the 0.5 m margin
    assert gf.breached(f, (11.0, 0.0, 1.0))
    assert not gf.breached(f, (3.2, 0.0, 1.0))  # 0.2 m into the hole
    assert gf.breached(f, (4.0, 0.0, 1.0))
    assert gf.breached(gf.Fence(max_hor_m=5.0), (3.0, 5.0, 1.0))  # 5.83 m: past 5.5 m
    assert not gf.breached(gf.Fence(max_hor_m=5.0), (3.0, 4.2, 1.0))  # 5.16 m


def test_a_fence_list_becomes_its_zones_in_the_frame_of_home():
    items = [*polygon(gf.POLYGON_INCLUSION, (-10, -10), (10, -10), (10, 10), (-10, 10)),
             at(5.0, 0.0, 0.0, gf.CIRCLE_EXCLUSION, param1=2.0),
             at(1.0, 1.0, 0.0, gf.FENCE_RETURN_POINT)]  # fmt: skip
    assert gf.check_fence(items) is None
    zs = gf.zones(items, HOME)
    assert len(zs) == 2 and zs[0].inclusion and not zs[1].inclusion
    # Degrees to metres and back: the vertices land within a centimetre of where they were set.
    assert all(math.dist(a, b) < 0.01 for a, b in zip(zs[0].vertices, SQUARE.vertices,
                                                       strict=True))  # fmt: skip
    assert math.dist(zs[1].centre, (5.0, 0.0)) < 0.01 and zs[1].radius == 2.0


@pytest.mark.parametrize("items, result", [
    (polygon(gf.POLYGON_INCLUSION, (0, 0), (5, 0)), ms.INVALID_PARAM1),  # two vertices
    (polygon(gf.POLYGON_INCLUSION, (0, 0), (5, 0), (5, 5))[:2], ms.INVALID_PARAM1),  # cut short
    ([*polygon(gf.POLYGON_INCLUSION, (0, 0), (5, 0), (5, 5))[:2],
      *polygon(gf.POLYGON_EXCLUSION, (1, 1), (2, 1), (2, 2))], ms.INVALID_PARAM1),  # mixed
    ([at(0, 0, 0, gf.CIRCLE_INCLUSION, param1=0.0)], ms.INVALID_PARAM1),
    ([at(0, 0, 0, gf.CIRCLE_INCLUSION, param1=math.nan)], ms.INVALID_PARAM1),
    ([at(0, 0, 0, ms.NAV_WAYPOINT)], ms.UNSUPPORTED),
    ([ms.Item(1, gf.CIRCLE_INCLUSION, param1=5.0, x=1, y=1)], ms.UNSUPPORTED_FRAME),  # LOCAL_NED
    ([ms.Item(ms.FRAME_GLOBAL_INT, gf.CIRCLE_INCLUSION, param1=5.0)], ms.INVALID_PARAM5_X),
])  # fmt: skip
def test_a_fence_list_the_vehicle_cannot_enforce_is_refused_with_the_code_of_its_fault(
    items, result
):
    why = gf.check_fence(items)
    assert why is not None and why.result == result and why.reason.startswith("fence item")


def test_rally_points_are_checked_and_a_return_picks_the_closest_safe_point():
    items = [at(20.0, 0.0, 5.0, gf.RALLY_POINT), at(0.0, -30.0, 5.0, gf.RALLY_POINT)]
    assert gf.check_rally(items) is None
    rally = gf.rally_points(items, HOME)
    assert gf.nearest_safe_point((15.0, 2.0, 3.0), rally) == pytest.approx((20.0, 0.0), abs=0.01)
    assert gf.nearest_safe_point((2.0, -10.0, 3.0), rally) == (0.0, 0.0)  # home is closer
    assert gf.nearest_safe_point((2.0, -10.0, 3.0), ()) == (0.0, 0.0)
    assert gf.check_rally([at(1, 1, 0, ms.NAV_WAYPOINT)]).result == ms.UNSUPPORTED
    assert gf.check_rally([at(1, 1, math.nan, gf.RALLY_POINT)]).result == ms.INVALID_PARAM7
