"""The pure cores of synchronized recording: NTP-style offsets, the clock table, the seq ledger."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.recording.clock_table import ClockTable
from hil.recording.seq_ledger import Arrival, SeqLedger
from hil.transport.clock_sync import Exchange, OffsetWindow, UncertaintyAlarm, best_of
from services._shell import fake_clock_offset_ns

MS = 1_000_000


@pytest.mark.parametrize("offset_ns, out_ns, back_ns, hold_ns", [
    (0, 1 * MS, 1 * MS, 0),
    (250 * MS, 1 * MS, 1 * MS, 50_000),
    (-3 * MS, 200_000, 200_000, 10_000),
    (7 * MS, 1 * MS, 1 * MS, 5 * MS),  # a slow replier: its own hold is not network time
])
def test_symmetric_legs_give_the_exact_offset_and_the_network_round_trip(offset_ns, out_ns, back_ns, hold_ns):
    t1 = 1_700_000_000_000_000_000
    t2 = t1 + out_ns + offset_ns
    t3 = t2 + hold_ns
    t4 = t3 - offset_ns + back_ns
    e = Exchange(t1, t2, t3, t4)
    assert e.offset_ns == offset_ns
    assert e.rtt_ns == out_ns + back_ns


@pytest.mark.parametrize("out_ns, back_ns", [(100_000, 3 * MS), (3 * MS, 100_000), (0, 2 * MS)])
def test_asymmetric_legs_stay_within_half_the_round_trip(out_ns, back_ns):
    offset_ns = 250 * MS
    t1 = 10**18
    e = Exchange(t1, t1 + out_ns + offset_ns, t1 + out_ns + offset_ns, t1 + out_ns + back_ns)
    assert e.offset_ns != offset_ns
    assert abs(e.offset_ns - offset_ns) <= e.rtt_ns // 2 + 1


def test_window_keeps_the_fastest_exchange_and_forgets_old_ones():
    w = OffsetWindow(size=3)
    assert w.estimate() is None
    fast = Exchange(0, 5 * MS + 100, 5 * MS + 100, 200)  # rtt 200 ns, offset 5 ms
    slow = Exchange(0, 6 * MS + 2 * MS, 6 * MS + 2 * MS, 4 * MS)  # rtt 4 ms
    for e in (fast, slow, slow):
        w.add(e)
    assert w.estimate().offset_ns == fast.offset_ns and w.estimate().samples == 3
    w.add(slow)  # the fast one leaves the window
    assert w.estimate().rtt_ns == 4 * MS and w.estimate().uncertainty_ns == 2 * MS
    assert best_of([]) is None and best_of([slow, fast]).rtt_ns == 200


def test_alarm_raises_once_and_clears_below_half_the_threshold():
    alarm = UncertaintyAlarm(threshold_ns=5 * MS)
    changes = [alarm.update(u) for u in (1 * MS, 6 * MS, 7 * MS, 4 * MS, 2 * MS, 6 * MS)]
    assert changes == [None, True, None, None, False, True]
    with pytest.raises(ValueError, match="threshold"):
        UncertaintyAlarm(0)


def test_clock_table_corrects_per_sender_run_and_summarises():
    table = ClockTable(alarm_threshold_ns=1 * MS)
    table.reference("recorder", "h0", "r0")
    assert table.offset_ns("r0") == 0 and table.offset_ns("unknown") is None
    assert table.round("controller", "h1", "b1", []) is None
    t1 = 10**18
    result = table.round("controller", "h1", "b1", [Exchange(t1, t1 + 250 * MS + 3 * MS, t1 + 250 * MS + 3 * MS,
                                                             t1 + 6 * MS)])
    assert table.offset_ns("b1") == 250 * MS and result.alarm_change is True  # 3 ms > 1 ms
    summary = table.summary()
    assert summary["controller@h1"]["offset_ns"] == 250 * MS
    assert summary["controller@h1"]["uncertainty_ns"] == 3 * MS and summary["controller@h1"]["alarms_raised"] == 1
    table.round("controller", "h1", "b2", [Exchange(t1, t1 + 100, t1 + 100, t1 + 200)])  # a restart: its own entry
    assert set(table.summary()) == {"recorder@h0", "controller@h1", "controller@h1#b2"}


def test_ledger_fills_holes_skips_duplicates_and_states_what_stays_missing():
    led = SeqLedger()
    arrivals = [led.arrive("a", "b", seq, seq * 0.005, now_s=10.0) for seq in (0, 1, 2, 6, 7)]
    assert arrivals == [Arrival.NEXT, Arrival.NEXT, Arrival.NEXT, Arrival.AHEAD, Arrival.NEXT]
    assert led.missing() == 3
    assert led.arrive("a", "b", 4, 0.02, now_s=11.0) is Arrival.FILLED
    assert led.arrive("a", "b", 4, 0.02) is Arrival.DUPLICATE and led.arrive("a", "b", 1, 0.005) is Arrival.DUPLICATE
    assert led.duplicates == 2
    assert led.gaps(older_than_s=5.0, now_s=12.0) == []  # recovery may still bring them
    gaps = led.gaps(older_than_s=5.0, now_s=16.0)
    assert [(g.first_seq, g.last_seq, g.count) for g in gaps] == [(3, 3, 1), (5, 5, 1)]
    assert math.isclose(gaps[0].after_t_s, 0.010) and math.isclose(gaps[0].before_t_s, 0.020)
    led.forget(gaps[0])
    assert led.missing() == 1 and led.arrive("a", "b", 3, 0.015) is Arrival.DUPLICATE
    assert led.arrive("a", "other-boot", 100, 0.5) is Arrival.NEXT  # a restart starts its own run


def test_ledger_keeps_edge_times_of_old_holes_over_long_runs():
    led = SeqLedger()
    led.arrive("a", "b", 0, 0.0)
    led.arrive("a", "b", 10, 0.05)
    for seq in range(11, 5000):
        led.arrive("a", "b", seq, seq * 0.005)
    (gap,) = led.gaps()
    assert (gap.first_seq, gap.last_seq, gap.after_t_s, gap.before_t_s) == (1, 9, 0.0, 0.05)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 60), min_size=1, max_size=120))
def test_ledger_gaps_equal_a_brute_force_count_of_what_is_missing(seqs):
    led = SeqLedger()
    for seq in seqs:
        led.arrive("a", "b", seq, seq * 0.5)
    start = seqs[0]  # the run starts at its first sample: anything below it counts as a duplicate
    seen = {seq for seq in seqs if seq >= start}
    missing = sorted(set(range(start, max(seen) + 1)) - seen)
    runs = []
    for seq in missing:
        if runs and runs[-1][1] == seq - 1:
            runs[-1][1] = seq
        else:
            runs.append([seq, seq])
    assert [(g.first_seq, g.last_seq, g.after_t_s, g.before_t_s) for g in led.gaps()] == \
        [(first, last, (first - 1) * 0.5, (last + 1) * 0.5) for first, last in runs]
    assert led.missing() == len(missing)
    assert led.duplicates == len(seqs) - len(seen)  # every arrival but the first of each accepted seq


@pytest.mark.parametrize("spec, service, expected", [
    (None, "controller", 0), ("", "controller", 0), ("controller=250000000", "controller", 250_000_000),
    ("plant=5,controller=-7", "controller", -7), ("plant=5", "controller", 0),
])
def test_fake_clock_offset_spec(spec, service, expected):
    assert fake_clock_offset_ns(service, spec) == expected


def test_fake_clock_offset_spec_rejects_a_bad_value():
    with pytest.raises(SystemExit, match="HIL_FAKE_CLOCK_OFFSET_NS"):
        fake_clock_offset_ns("controller", "controller=lots")


@settings(max_examples=200, deadline=None)
@given(t=st.floats(allow_nan=False), seq=st.integers(0, 2**64 - 1), boot=st.text(max_size=150),  # past 127 B: the fallback
       publish_ns=st.integers(-2**63, 2**63 - 1), q=st.lists(st.floats(allow_nan=False), max_size=4))
def test_recorders_header_read_equals_protobufs(t, seq, boot, publish_ns, q):
    from hil.messages.heave_hil_pb2 import Header, PlantState
    from services.recorder import header_of

    header = Header(t=t, seq=seq, boot=boot, publish_time_ns=publish_ns)
    payload = PlantState(header=header, q=q, arm_state="ARMED").SerializeToString()
    assert header_of(payload) == header
    assert header_of(PlantState(q=q).SerializeToString()) == Header()  # no header: the default, as protobuf reads it
