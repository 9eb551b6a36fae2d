"""Issue 15's prediction table: each scenario on seeds 1-4 with the deck predictor off and on (`hil sim`'s compiled loop).

    ./dev python tools/prediction_table.py [scenario ...] [--seeds 1,2,3,4] [--set KEY=VALUE ...]

Prints a markdown table: motion-compensation efficiency (horizontal / vertical), residual, the MRU preset's ceiling
and the residual over the pose error at the tool (MRU sessions), payload swing RMS after 10 s (docs/prediction.md).
"""
from __future__ import annotations

import argparse

from hil.scenario.schema import load_scenario
from hil.sim.session import simulate

SCENARIOS = ("paper-c-pitch", "paper-c-pitch-mru-high-grade", "paper-c-pitch-mru-mid-grade", "vessel-head",
             "vessel-head-mru-high-grade", "vessel-head-mru-mid-grade")


def _pct(v) -> str:
    return "-" if v is None else f"{100.0 * v:.2f} %"


def row(name: str, seed: int, prediction: str, extra: list[str]) -> str:
    m = simulate(load_scenario(name, [f"seed={seed}", f"controller.prediction='{prediction}'", *extra]), None).metrics
    ratio = m.get("C_mru_residual_over_ceiling")
    return (f"| {name} | {seed} | {m['prediction']} | {_pct(m['C_motion_efficiency'])} "
            f"({_pct(m['C_motion_efficiency_horizontal'])} / {_pct(m['C_motion_efficiency_vertical'])}) | "
            f"{m['C_motion_residual_horizontal_mm']:.2f} / {m['C_motion_residual_vertical_mm']:.2f} mm | "
            f"{_pct(m.get('C_mru_ceiling'))} | {'-' if ratio is None else f'{ratio:.2f}'} | {m['C_q4_rms_deg']:.3f} deg |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key (both runs)")
    args = ap.parse_args()
    print("| scenario | seed | prediction | motion efficiency (horizontal / vertical) | residual h / v | MRU ceiling "
          "| residual / pose error at the tool | swing RMS |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        for seed in (int(s) for s in args.seeds.split(",")):
            for prediction in ("off", "ar"):
                print(row(name, seed, prediction, args.set), flush=True)


if __name__ == "__main__":
    main()
