"""A minute of soak (tests/soak.py; bench/soak.py runs the hour): every mission passes, no
process gains file descriptors or memory once warm, the message rates hold, and the record
lost nothing."""

from __future__ import annotations

import re

import pytest

from tests.soak import soak

pytestmark = pytest.mark.wall  # `quadlink up` sends to the host's 14550


def test_a_minute_of_back_to_back_missions_leaks_nothing_and_loses_nothing(tmp_path):
    s = soak(tmp_path, 60.0, 53, sample_s=5.0)
    assert s.missions and all(s.missions), s.reasons
    warm = next(i for i, t in enumerate(s.t) if t >= 20.0)
    for name in s.rss_mb:
        fds = s.fds[name][warm:]
        assert max(fds) - min(fds) <= 2, (name, s.fds[name])
        assert s.rss_mb[name][-1] - s.rss_mb[name][warm] < 20.0, (name, s.rss_mb[name])
    for k, hz in (("ATTITUDE", 20.0), ("HIGHRES_IMU", 50.0), ("LOCAL_POSITION_NED", 10.0)):
        got = [r.get(k, 0.0) for r in s.rates[warm:]]
        assert all(0.7 * hz < g < 1.3 * hz for g in got), (k, got)
    # Nothing missing by sequence number; a gap (half a second without a frame) is reported,
    # not asserted: a loaded machine can stall the recorder's process that long.
    assert re.match(r"\d+ frames, 0 missing by their MAVLink sequence numbers", s.record), s.record
