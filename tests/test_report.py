"""The reproduction report regenerates, and says what the runs measured."""

from __future__ import annotations

import re

import pytest

from quadlink.config import Config
from quadlink.output import metrics_of
from quadlink.report import Row, render, write_report
from quadlink.simulate import simulate


@pytest.mark.slow
def test_report_regenerates_with_every_run(tmp_path):
    text = write_report(Config(), tmp_path / "reproduction.md").read_text()
    for heading in ("## fixed-point", "## takeoff", "## spiral", "## The paper's claims"):
        assert heading in text
    matrix = [ln for ln in text.splitlines() if re.match(r"\| (hybrid|cascaded)", ln)]
    sweep = [ln for ln in text.splitlines() if re.match(r"\| \d", ln)]
    assert len(matrix) == 3 * 3 * 2 and len(sweep) == 5 * 2


def test_report_states_the_settling_bound_and_the_verdicts():
    cfg = Config()
    rows = [
        Row(scenario, controller, "none", metrics_of(simulate(cfg, scenario, controller, "none")))
        for scenario in ("fixed-point", "spiral")
        for controller in ("hybrid", "hybrid-bl", "pid")
    ]
    text = render(cfg, rows, "defaults")
    assert "ln(50)/lambda3 = 3.91 s" in text
    assert "does not reproduce in the 2 % band" in text  # 4.6 s > 3.5 s with Table 2's gains
