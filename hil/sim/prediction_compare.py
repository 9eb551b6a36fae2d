"""The same session with the deck predictor off and on (`hil review --compare-prediction`, `hil sim
--compare-prediction`): both played by `hil sim`'s loop, their motion metrics side by side (docs/prediction.md).

"On" is controller.prediction = "ar" with the scenario's own horizons and figures (an MRU scenario carries its
preset's); a recording's scenario is its recorded one, replayed."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from hil.review.series import load_session
from hil.scenario.schema import LoadedScenario
from hil.sim.session import simulate

# What prediction is for: the motion metric, the MRU's ceiling and the residual against it, ship to ship's
# relative error (a ship-to-ship scenario only), the payload's swing.
COMPARED = ("C_motion_efficiency", "C_motion_efficiency_horizontal", "C_motion_efficiency_vertical",
            "C_motion_residual_horizontal_mm", "C_motion_residual_vertical_mm", "C_mru_ceiling",
            "C_mru_residual_over_ceiling", "S2S_relative_motion_rms_mm", "S2S_relative_error_rms_mm",
            "S2S_error_over_motion", "C_q4_rms_deg")
MODES = ("off", "ar")


def with_prediction(loaded: LoadedScenario, mode: str) -> LoadedScenario:
    sc = loaded.scenario
    return dataclasses.replace(loaded, scenario=dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, prediction=mode)))


def recorded_scenario(path: str | Path) -> LoadedScenario:
    """The scenario a recording was made of, as it was resolved (its overrides included), to play again."""
    _series, scenario, config, _rec = load_session(path)
    return LoadedScenario(scenario, config.get("rig_patch", {}), str(path), config.get("plant_rig_patch", {}))


def compare(loaded: LoadedScenario) -> dict[str, dict]:
    """Each mode's metrics ("off", "ar"), metrics only."""
    return {mode: simulate(with_prediction(loaded, mode), None).metrics for mode in MODES}


def format_comparison(runs: dict[str, dict], recorded: dict | None = None) -> str:
    """The compared metrics, one column per run (the recording's own first, when given)."""
    cols = {**({"recorded": recorded} if recorded is not None else {}), **{f"prediction {k}": m for k, m in runs.items()}}
    keys = ["prediction"] + [k for k in COMPARED if any(m.get(k) is not None for m in cols.values())]
    cell = lambda v: "-" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v))  # noqa: E731
    table = [["", *cols]] + [[k, *(cell(m.get(k)) for m in cols.values())] for k in keys]
    widths = [max(len(r[c]) for r in table) for c in range(len(table[0]))]
    return "\n".join("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip() for r in table)
