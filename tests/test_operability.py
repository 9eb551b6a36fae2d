"""`hil operability`: limiting Hs, bounds over unknown cells, steepness, Tz -> Tp, workability; by hand-made rows
(the numbers are worked out here) and once through the command on a real sweep's results."""
from __future__ import annotations

import math
import re

import pytest
from hil_process import hil_in_process
from hypothesis import given
from hypothesis import strategies as st

from hil.sweep import operability as opm
from hil.sweep.results import write_tables

HS, TP = "platform.spec.hs_m", "platform.spec.tp_s"


def row(hs, tp, value=None, status="ok", seed=1, **more):
    r = {"cell": 0, "cell_key": f"{hs},{tp},{seed}", "seed": seed, "status": status, "note": "", HS: hs, TP: tp,
         "config.platform.spec.kind": "pm", "config.platform.spec.gamma": None, **more}
    if value is not None:
        r["C_tool_vertical_rms_m"] = value
    return r


CRIT = [opm.parse_criterion("C_tool_vertical_rms_m<=0.01")]


def test_the_limiting_hs_is_the_largest_below_which_every_cell_passes():
    rows = [row(1, 10, 0.002), row(2, 10, 0.012), row(3, 10, 0.004),  # 3 m passes, but 2 m already failed
            row(1, 12, 0.001), row(2, 12, 0.005), row(3, 12, 0.009),
            row(1, 12, 0.003, seed=2), row(2, 12, 0.011, seed=2), row(3, 12, 0.002, seed=2)]  # seed 2 fails at 2 m
    op = opm.judge(rows, CRIT, HS, TP)
    assert [(lim.tp_s, lim.lower_hs_m, lim.upper_hs_m) for lim in op.limits] == [(10, 1, 1), (12, 1, 1)]
    assert op.cells[(2.0, 12.0)].state == "fail"
    assert op.cells[(1.0, 12.0)].margin == pytest.approx((0.01 - 0.003) / 0.01)  # the tighter seed's
    assert op.cells[(2.0, 10.0)].margin == pytest.approx(-0.2)


def test_unplayable_and_failed_cells_give_bounds_never_passes():
    rows = [row(1, 10, 0.002), row(2, 10, status="unplayable", note="beyond the EM1500 envelope: ..."),
            row(3, 10, 0.003), row(4, 10, 0.02),
            row(1, 12, 0.002), row(2, 12, 0.002), row(3, 12, status="failed", note="boom")]
    op = opm.judge(rows, CRIT, HS, TP)
    lim10, lim12 = op.limits
    assert (lim10.lower_hs_m, lim10.upper_hs_m, lim10.upper_top) == (1, 3, False)
    # no 4 m cell at Tp 12: not swept is not a pass either
    assert (lim12.lower_hs_m, lim12.lower_top, lim12.upper_hs_m, lim12.upper_top) == (2, False, 3, False)
    assert op.cells[(2.0, 10.0)].state == "unplayable" and "envelope" in op.cells[(2.0, 10.0)].note


def test_a_sea_beyond_the_steepness_limit_is_unknown_even_when_it_passes():
    # DNV-RP-C205: Hs <= Sp g Tp^2 / (2 pi), Sp = 1/15 up to Tp 8 s: 1.665 m at Tp 4 s
    assert opm.steepness_limit_hs_m(4.0) == pytest.approx(9.81 * 16 / (15 * 2 * math.pi))
    assert opm.steepness_limit_hs_m(15.0) == pytest.approx(9.81 * 225 / (25 * 2 * math.pi))
    assert opm.steepness_limit_hs_m(11.5) == pytest.approx((1 / 15 + 1 / 25) / 2 * 9.81 * 11.5**2 / (2 * math.pi))
    op = opm.judge([row(1, 4, 0.001), row(2, 4, 0.001)], CRIT, HS, TP)
    assert op.cells[(2.0, 4.0)].state == "steep"
    assert (op.limits[0].lower_hs_m, op.limits[0].upper_hs_m, op.limits[0].upper_top) == (1, 2, True)


@given(st.floats(1.0, 10.0))
def test_tz_over_tp_is_the_pierson_moskowitz_ratio_at_gamma_one_and_rises_with_gamma(gamma):
    assert opm.tz_over_tp(1.0) == pytest.approx(0.7117, abs=1e-4)  # analytic PM: 0.7104
    assert opm.tz_over_tp(gamma) >= opm.tz_over_tp(1.0) - 1e-12


def test_workability_counts_the_bins_under_the_limit_and_bounds_the_unknown():
    tp_of = {tz: tz / opm.tz_over_tp(1.0) for tz in (7.0, 8.0)}  # 9.84 s and 11.24 s
    rows = [row(h, tp, 0.001) for tp in (9, 10, 11, 12) for h in (1, 2)]
    rows += [row(3, tp, 0.02) for tp in (9, 10, 11, 12)]  # 3 m fails everywhere: the limit is 2 m
    rows[1] = row(2, 9, status="unplayable")  # at Tp 9 s only 1 m is known to pass
    op = opm.judge(rows, CRIT, HS, TP)
    bins = [opm.ScatterBin(0, 1, 7.0, 10), opm.ScatterBin(1, 2, 7.0, 20), opm.ScatterBin(2, 3, 7.0, 30),
            opm.ScatterBin(1, 2, 8.0, 40), opm.ScatterBin(0, 1, 20.0, 100)]  # Tz 20 s: Tp 28 s, outside the sweep
    assert 9 < tp_of[7.0] < 10 and 11 < tp_of[8.0] < 12
    w = opm.workability(op, bins, "pm", None)
    # lower: Tz 7 between Tp 9 (limit 1) and 10 (2) takes 1 m: only the 0-1 m bin; Tz 8: 1-2 m works
    assert w.lower_pct == pytest.approx(100 * (10 + 40) / 200)
    # upper: the unplayable cell passes, so 2 m at Tz 7; the bin outside the sweep counts as workable
    assert w.upper_pct == pytest.approx(100 * (10 + 20 + 40 + 100) / 200)


def test_bad_criteria_and_scatter_files_are_one_line_errors(tmp_path):
    for text, says in (("C_x=0.1", "expected METRIC<=LIMIT"), ("C_x<=abc", "not a number"), ("C_x<=inf", "finite")):
        with pytest.raises(opm.OperabilityError, match=says):
            opm.parse_criterion(text)
    with pytest.raises(opm.OperabilityError, match="no metric 'C_nope'.*metrics: C_tool_vertical_rms_m"):
        opm.judge([row(1, 8, 0.001)], [opm.parse_criterion("C_nope<=1")], HS, TP)
    bad = tmp_path / "s.csv"
    bad.write_text("hs_low_m,hs_high_m,tz_s,occurrences\n0,1,nan,3\n")
    with pytest.raises(opm.OperabilityError, match="data row 1"):
        opm.read_scatter(bad)


def test_the_shipped_scatter_is_the_published_one():
    from hil.sweep.report import SHIPPED_SCATTER

    bins = opm.read_scatter(SHIPPED_SCATTER["north-atlantic"])
    assert sum(b.occurrences for b in bins) == pytest.approx(100000, abs=0.5)
    by_hs = {}
    for b in bins:
        by_hs[b.hs_high_m] = by_hs.get(b.hs_high_m, 0) + b.occurrences
    # the published row totals (each row's entries are rounded to 0.1, so they add up to within 0.5)
    for hs_high, total in ((1, 3050), (2, 22575), (3, 23810), (4, 19128), (5, 13289), (6, 8328), (10, 626)):
        assert by_hs[hs_high] == pytest.approx(total, abs=0.5)


def test_the_command_writes_the_table_heatmap_page_and_workability(tmp_path):
    rows = [row(h, tp, 0.004 * h, cell=i) for i, (h, tp) in enumerate((h, tp) for tp in (6, 8, 10) for h in (1, 2, 3))]
    rows[2] = row(3, 6, status="unplayable", note="beyond the EM1500 envelope: heave velocity")
    write_tables(tmp_path, rows)
    done = hil_in_process("operability", str(tmp_path), "--criterion", "C_tool_vertical_rms_m<=0.01",
                          "--scatter", "north-atlantic")
    assert done.returncode == 0, done
    assert re.search(r"^\s+6\s+2 \.\. >= 3\s", done.stdout, re.M), done.stdout  # Tp 6: 3 m is unplayable
    assert re.search(r"^\s+8\s+2\s", done.stdout, re.M), done.stdout
    work = re.search(r"workability \(.*\): ([0-9.]+) % \.\. ([0-9.]+) %", done.stdout)
    assert work and float(work.group(1)) < float(work.group(2)), done.stdout
    page = (tmp_path / "operability.html").read_text()
    assert "data:image/png;base64," in page and not re.search(r"(src|href)=\"(https?:)?//", page)
    assert (tmp_path / "operability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "operability.csv").read_text().splitlines()[1].startswith("6.0,2.0,3.0,")
    bad = hil_in_process("operability", str(tmp_path), "--criterion", "C_nope<=1")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "no metric 'C_nope'" in bad.stderr, bad
    missing = hil_in_process("operability", str(tmp_path / "nothing"), "--criterion", "C_x<=1")
    assert missing.returncode == 2 and "no sweep results" in missing.stderr, missing
