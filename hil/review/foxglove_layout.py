"""The Foxglove layout of a session: the rig in 3-D, q4, tool vertical vs heave, valves, events.

``deploy/foxglove/heave-hil-layout.json`` is this layout for the default session name
("local"); for another session write your own with

    python -m hil.review.foxglove_layout --session lab1 --out lab1-layout.json

and import it in Foxglove (Layouts -> Import from file). Topics are the Zenoh key expressions
(no leading slash); Foxglove's message paths read them as written (``hil/local/plant/state.q[3]``).
Plots use receive time (the MCAP log_time, on the recorder's clock).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from hil.transport import keys

CRANE_TF_TOPIC = "viz/crane_tf"  # the URDF's link frames: in recordings (recorder, hil sim) and from the live bridge
URDF_URI = "package://heave_hil/crane.urdf"  # the bridge serves the crane's URDF under this asset URI

DEFAULT_SESSION = "local"
SHIPPED = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "heave-hil-layout.json"
SHIPPED_LIVE = SHIPPED.with_name("heave-hil-live-layout.json")  # for `hil view --foxglove` / `hil run --foxglove-port`
LIVE_WINDOW_S = 30.0  # what a live plot shows: the last 30 s
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd")


def _plot(title: str, paths: list[tuple[str, str]]) -> dict:
    return {
        "foxglovePanelTitle": title,
        "paths": [{"value": value, "label": label, "enabled": True, "timestampMethod": "receiveTime",
                   "color": _COLORS[i % len(_COLORS)]} for i, (value, label) in enumerate(paths)],
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }


def _split(direction: str, first, second, percent: float) -> dict:
    return {"direction": direction, "first": first, "second": second, "splitPercentage": percent}


def build_layout(session: str = DEFAULT_SESSION, *, live: bool = False) -> dict:
    """The layout as a dict (JSON-ready) for recordings of ``session``; ``live``: for a session served by
    `hil view --foxglove` (plots follow the last 30 s, the Log panel shows the bridge's viz/log)."""
    crane, platform = keys.topic(session, "viz/crane"), keys.topic(session, "viz/platform")
    crane_tf = keys.topic(session, CRANE_TF_TOPIC)
    state, status = keys.topic(session, "plant/state"), keys.topic(session, "controller/status")
    command = keys.topic(session, "controller/command")
    config = {
        "3D!rig": {
            "foxglovePanelTitle": "rig (platform transform, crane SceneUpdate and its URDF at viz/crane_tf)",
            "followTf": "world",
            "followMode": "follow-pose",
            "cameraState": {"perspective": True, "distance": 4.0, "phi": 75.0, "thetaOffset": 0.0,
                            "target": [0.8, 0.0, 0.6], "targetOffset": [0.0, 0.0, 0.0],
                            "targetOrientation": [0.0, 0.0, 0.0, 1.0], "fovy": 45.0, "near": 0.01, "far": 500.0},
            "scene": {"enableStats": False, "transforms": {"showLabel": True, "axisScale": 0.5}},
            "transforms": {"frame:world": {"visible": True}, "frame:platform": {"visible": True}},
            "topics": {crane: {"visible": True}, platform: {"visible": True}, crane_tf: {"visible": True}},
            "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": "world", "size": 4,
                                "divisions": 8, "lineWidth": 1, "color": "#248eff80",
                                "position": [0, 0, 0], "rotation": [0, 0, 0], "order": 1},
                       # the crane's URDF (the bridge serves it; for a file opened alone, point the layer at
                       # deploy/foxglove/heave-hil-crane.urdf), its links at the frames of viz/crane_tf
                       "crane-urdf": {"layerId": "foxglove.Urdf", "instanceId": "crane-urdf", "label": "crane (URDF)",
                                      "visible": True, "sourceType": "url", "url": URDF_URI, "framePrefix": "",
                                      "displayMode": "visual", "order": 2}},
            "publish": {"type": "point", "poseTopic": "/move_base_simple/goal", "pointTopic": "/clicked_point",
                        "poseEstimateTopic": "/initialpose", "poseEstimateXDeviation": 0.5,
                        "poseEstimateYDeviation": 0.5, "poseEstimateThetaDeviation": 0.26},
            "imageMode": {},
        },
        "Plot!q4": _plot("pendulum q4 [rad] and compensation", [
            (f"{state}.q[3]", "q4 (truth)"),
            (f"{status}.q4_estimate", "q4 estimate"),
            (f"{status}.lqr_velocity", "lqr_velocity [m/s]"),
        ]),
        "Plot!heave": _plot("tool global vertical vs heave [m]", [
            (f"{state}.tool_global[1]", "tool global vertical"),
            (f"{state}.heave", "heave"),
            (f"{state}.tool_local[1]", "tool local x2"),
        ]),
        "Plot!valves": _plot("valve commands u [-1, 1]", [
            (f"{command}.u[0]", "u1 (cylinder 1)"),
            (f"{command}.u[1]", "u2 (cylinder 2)"),
            (f"{command}.u[2]", "u3 (telescope)"),
            (f"{status}.valve_scale", "valve_scale"),
        ]),
        "Plot!tracking": _plot("tool point in L: reference and measured [m]", [
            (f"{status}.x_ref[0]", "x1 reference"),
            (f"{state}.tool_local[0]", "x1 measured"),
            (f"{status}.x_ref[1]", "x2 reference"),
            (f"{state}.tool_local[1]", "x2 measured"),
        ]),
        # Foxglove's Log panel reads foxglove.Log; the events stream is heave_hil.Event, so the
        # table shows it field by field, and the Log panel shows viz/log when a recorder writes it.
        "Table!events": {"foxglovePanelTitle": "events", "topicPath": keys.topic(session, "events")},
        "RosOut!log": {"foxglovePanelTitle": "log (foxglove.Log)", "topicToRender": f"{keys.session_prefix(session)}/viz/log",  # the live bridge's (not recorded)
                       "searchTerms": [], "minLogLevel": 1},
    }
    if live:  # a running session: the plots scroll with it; the bridge writes the events as foxglove.Log
        for panel in config.values():
            if "paths" in panel:
                panel["followingViewWidth"] = LIVE_WINDOW_S
        config["RosOut!log"]["foxglovePanelTitle"] = "events (foxglove.Log from the bridge)"
        # the crane drawn from its URDF (the bridge serves it as an asset) at the link frames of viz/crane_tf;
        # the SceneUpdate's line drawing stays available, hidden
        rig = config["3D!rig"]
        rig["foxglovePanelTitle"] = "rig (platform transform + the crane's URDF at viz/crane_tf)"
        rig["topics"][crane] = {"visible": False}
    layout = _split(
        "row",
        _split("column", "3D!rig", _split("row", "Table!events", "RosOut!log", 60), 65),
        _split("column", _split("column", "Plot!q4", "Plot!heave", 50),
               _split("column", "Plot!valves", "Plot!tracking", 50), 50),
        55,
    )
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}, "layout": layout}


def layout_json(session: str = DEFAULT_SESSION, *, live: bool = False) -> str:
    return json.dumps(build_layout(session, live=live), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--session", default=DEFAULT_SESSION, help="session name in the topics (hil/<session>/...)")
    parser.add_argument("--out", default=None, help="file to write (default: stdout)")
    parser.add_argument("--live", action="store_true", help="the layout for a live session (hil view --foxglove)")
    args = parser.parse_args(argv)
    text = layout_json(args.session, live=args.live)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
