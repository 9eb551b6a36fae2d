"""The LQR gain cache: python-control's solution, read back bit for bit; a bad entry is solved again; a
process with a warm cache designs the controller without importing python-control at all."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_controller import swing
from crane_controller.model import PayloadModel
from hil.scenario import gain_cache
from hil.scenario.build import build, controller_design
from hil.scenario.schema import load_scenario

A, B = swing.offset_pendulum_state_space(PayloadModel(com_distance_m=0.2, mass_kg=3.0, inertia_com_kgm2=0.01,
                                                      damping_Nms=0.01))
Q, R = (1.0, 2.0, 30.0, 0.5), 0.3


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(gain_cache.CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def _entries(cache) -> list:
    return sorted(cache.glob(f"{gain_cache.KIND}-*.json"))


def _solver_refused(*_args):
    raise AssertionError("solved again: the cache was not read")


def test_a_solved_gain_is_read_back_exactly_without_solving_again(cache, monkeypatch):
    solved = swing.lqr_gain(A, B, Q, R)
    assert gain_cache.lqr_gain(A, B, Q, R) == solved
    assert len(_entries(cache)) == 1
    monkeypatch.setattr(swing, "lqr_gain", _solver_refused)
    assert gain_cache.lqr_gain(A, B, Q, R) == solved


@settings(max_examples=25, deadline=None)
@given(q=st.tuples(*[st.floats(0.01, 100.0)] * 4), r=st.floats(0.01, 10.0))
def test_any_weights_round_trip_bit_for_bit(tmp_path_factory, q, r):
    os.environ[gain_cache.CACHE_ENV] = str(tmp_path_factory.mktemp("cache"))
    try:
        solved = gain_cache.lqr_gain(A, B, q, r)  # solved and written
        assert gain_cache.lqr_gain(A, B, q, r) == solved == swing.lqr_gain(A, B, q, r)  # read back
    finally:
        del os.environ[gain_cache.CACHE_ENV]


@pytest.mark.parametrize("spoil", ["garbage", "other inputs", "wrong length", "not finite"])
def test_a_spoilt_entry_is_solved_again_and_rewritten(cache, spoil):
    solved = gain_cache.lqr_gain(A, B, Q, R)
    (path,) = _entries(cache)
    entry = json.loads(path.read_text())
    if spoil == "garbage":
        path.write_text("{not json")
    else:
        if spoil == "other inputs":
            entry["inputs"]["r"] = 99.0
        elif spoil == "wrong length":
            entry["gain"] = entry["gain"][:2]
        else:
            entry["gain"][0] = float("nan")
        path.write_text(json.dumps(entry))
    assert gain_cache.lqr_gain(A, B, Q, R) == solved
    assert json.loads(path.read_text())["gain"] == list(solved)


def test_another_solver_version_is_another_entry(cache, monkeypatch):
    gain_cache.lqr_gain(A, B, Q, R)
    monkeypatch.setattr(gain_cache, "_solver_versions", lambda: "control 0.0 slycot absent scipy 0.0 numpy 0.0")
    gain_cache.lqr_gain(A, B, Q, R)
    assert len(_entries(cache)) == 2  # an upgraded solver never reads the old one's floats


def test_a_cache_that_cannot_be_written_costs_time_not_the_result(tmp_path, monkeypatch):
    blocked = tmp_path / "a-file"
    blocked.write_text("")  # a file where the cache directory would be
    monkeypatch.setenv(gain_cache.CACHE_ENV, str(blocked / "cache"))
    assert gain_cache.lqr_gain(A, B, Q, R) == swing.lqr_gain(A, B, Q, R)


def test_without_a_home_directory_nothing_is_written_and_the_gain_is_exact(tmp_path, monkeypatch):
    import pwd

    def no_such_user(_uid):
        raise KeyError("no passwd entry")

    for name in (gain_cache.CACHE_ENV, "XDG_CACHE_HOME", "HOME"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(pwd, "getpwuid", no_such_user)  # a container's arbitrary uid: no home to be found
    monkeypatch.chdir(tmp_path)
    assert gain_cache.cache_dir() is None
    assert gain_cache.lqr_gain(A, B, Q, R) == swing.lqr_gain(A, B, Q, R)
    assert list(tmp_path.iterdir()) == []  # no "~" folder in the working directory


def test_with_a_warm_cache_a_process_designs_the_controller_without_python_control(cache):
    setup = build(load_scenario("paper-c"))
    design = controller_design(setup)  # warms the cache
    probe = ("import sys; from hil.scenario.build import build, controller_design; "
             "from hil.scenario.schema import load_scenario; "
             "d = controller_design(build(load_scenario('paper-c'))); "
             "print(repr((d.paper_gain, d.lqr4_gain)), 'control' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         env={**os.environ, gain_cache.CACHE_ENV: str(cache)}).stdout.split("\n")[0]
    assert out == f"{(design.paper_gain, design.lqr4_gain)!r} False"
    import crane_controller as cc
    assert cc.design(setup.controller) == design  # python-control's own design, solved here
