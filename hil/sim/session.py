"""Run a scenario in one process, record it, and compute its metrics from the recording."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from hil.config import to_plain
from hil.messages.codec import crane_geometry
from hil.recording.session_file import McapSink
from hil.review import metrics as metrics_mod
from hil.review.series import SeriesCollector, load_session
from hil.review.urdf import CraneTransforms, crane_urdf
from hil.scenario.build import SessionSetup, build, controller_design
from hil.scenario.schema import LoadedScenario
from hil.sim import compiled as sim_compiled
from hil.sim.loop import SimResult, run


def resolved_config(setup: SessionSetup) -> dict:
    design = controller_design(setup)
    return {
        "scenario": to_plain(setup.scenario),
        "rig_patch": setup.loaded.rig_patch,
        "rig": to_plain(setup.rig),
        "plant_rig_patch": setup.loaded.plant_rig_patch,
        "plant_truth": {"valve_flow_scale": setup.plant.valve_flow_scale,
                        "payload_mass_scale": setup.plant.payload_mass_scale,
                        **({"rig": to_plain(setup.plant.rig)} if setup.plant.rig != setup.rig else {})},
        "controller": to_plain(setup.controller),
        "controller_design": {"w_inv": list(design.w_inv), "paper_lqr_K": list(design.paper_gain),
                              "lqr4_K": list(design.lqr4_gain)},
        "platform_geometry": to_plain(setup.platform_geometry),
        "initial_q": list(setup.initial_q),
        "seeds": {"sensor_noise": setup.scenario.seed},
    }


def period_of(setup: SessionSetup) -> float:
    p = setup.rig.payload
    return metrics_mod.pendulum_period_s(p.com_distance_m, p.mass_kg * setup.plant.payload_mass_scale, p.inertia_com_kgm2)


@dataclass
class SimOutcome:
    result: SimResult
    metrics: dict
    path: Path | None


def simulate(loaded: LoadedScenario, out: Path | None, progress=None, compiled: bool = True) -> SimOutcome:
    """The session, recorded to `out` (None: metrics only), played by the compiled loop where it can
    (hil.sim.compiled: the same numbers), else by the Python loop (hil.sim.loop.run; also with compiled=False)."""
    setup = build(loaded)
    period = period_of(setup)
    if out is None:
        played = sim_compiled.run(setup, None, progress) if compiled else None  # None: only the Python loop plays it
        if played is not None:
            result, series = played
            return SimOutcome(result, metrics_mod.compute(series, setup.scenario, period), None)
        collector = SeriesCollector(int(round(setup.scenario.duration_s / setup.control_dt_s)) + 1,
                                    setup.plant.rig.geometry.base_offset_m, setup.mru)
        result = run(setup, collector, progress)
        return SimOutcome(result, metrics_mod.compute(collector.series(), setup.scenario, period), None)
    out.parent.mkdir(parents=True, exist_ok=True)
    sink = McapSink(out, setup.scenario.recording.session, resolved_config(setup), setup.scenario.controller.swing_damping,
                    crane_geometry(setup.plant.rig), crane=CraneTransforms(crane_urdf(setup.plant.rig)),
                    target=setup.target is not None)
    try:
        sink.event(0.0, 0, "adapter", "armed", "hil sim arms the simulated plant at t = 0")
        for i, sw in enumerate(setup.schedule.switches if setup.schedule else ()):  # as the platform generator logs them
            kind = "profile_cancelled" if sw.profile is None else "profile_started"
            sink.event(sw.at_s, i + 1, "platform", kind, f"{sw.name} from t = {sw.at_s:.4f} s (cross-fade over {sw.fade_s:g} s)")
        played = sim_compiled.run(setup, sink, progress) if compiled else None
        result = played[0] if played is not None else run(setup, sink, progress)
    finally:
        sink.close()
    series, scenario, _, _ = load_session(out)
    return SimOutcome(result, metrics_mod.compute(series, scenario, period), out)


def progress_bar(total_s: float):
    """A `Progress` over simulated seconds and the callback `run` reports session time to."""
    from hil.progress import Progress

    bar = Progress(max(1, int(round(total_s * 10))), f"sim {total_s:.1f} s")

    def show(t_s: float) -> None:
        bar.update(int(t_s * 10), f"t = {t_s:7.1f} s")

    return bar, show


def write_metrics_json(path: Path, metrics: dict) -> None:
    path.write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
