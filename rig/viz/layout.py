"""The shipped Foxglove layout (docs/foxglove/layout.json), built with the SDK's layout types.

    python -m rig.viz.layout docs/foxglove/layout.json     # regenerate the shipped file

The file is in the form the Foxglove app imports (Layouts -> Import from file): `configById`
and a split tree, converted from the SDK's layout types (`app_layout`); `make_layout()` is the
SDK object itself, for the SDK's notebook widget.

One layout serves a recording and a live run alike: the topic names are the rig's own
(`sim/state`, ..., and the scene's `viz/*`), the same in run.mcap and on the live server.
- 3D panel: display frame `map` (z up), following the vehicle's position;
- plots: North velocity against its setpoint; the swing angles in degrees; the MPC's solve
  time against its tick period (Ts); %CPU per node (monitor/<node>, real-time runs);
- the event log (`viz/log`, every `*/event` as a foxglove.Log).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import foxglove.layouts as fl

from rig import registry
from rig.viz.scene import LOG_TOPIC, SCENE_TOPIC, TRAIL_TOPIC, VEHICLE_TOPIC

NODES = registry.PROCESS_NODES
LAYOUT_PATH = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "layout.json"


def _plot(title: str, series: list[tuple[str, str]], y_label: str) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label, enabled=True) for path, label in series],
        show_legend=True, legend_display="top", y_axis_label=y_label))


def three_dee() -> fl.ThreeDeePanel:
    topics = {t: fl.BaseRendererSceneUpdateTopicSettings(visible=True)
              for t in (SCENE_TOPIC, VEHICLE_TOPIC, TRAIL_TOPIC)}
    return fl.ThreeDeePanel(title="3D: vehicle, cable, payload, setpoints, MPC plan", config=fl.ThreeDeeConfig(
        follow_tf="body", fixed_frame="map", follow_mode="follow-position",
        camera_state=fl.ThreeDeeCameraState(distance=4.0, perspective=True, phi=65.0,
                                            theta_offset=-60.0, target_offset=(0.0, 0.0, 0.0)),
        topics=topics,  # type: ignore[arg-type]  # the SDK types topics as its own settings class; a dict is what it serialises
        layers={"grid": fl.BaseRendererGridLayerSettings(frame_id="map", size=20, divisions=20,
                                                         visible=True)}))


def make_layout() -> fl.Layout:
    velocity = _plot("North velocity vs setpoint", [
        ("sim/state.velocity[0]", "v North (truth)"),
        ("companion/stats.reference_velocity", "reference"),
        ("fc/acc_setpoint.velocity_setpoint[0]", "fc velocity setpoint"),
    ], "m/s")
    swing = _plot("Swing angle", [  # .@rad2deg: one of the Plot panel's math functions
        ("sim/payload.swing_n.@rad2deg", "swing North"),
        ("sim/payload.swing_e.@rad2deg", "swing East"),
    ], "deg")
    solve = _plot("Solve time vs Ts", [
        ("companion/stats.solve_wall_s", "solve (wall)"),
        ("companion/stats.period_s", "tick period (Ts)"),
    ], "s")
    cpu = _plot("%CPU per node", [(f"monitor/{n}.cpu_percent", n) for n in NODES], "% of one core")
    log = fl.LogPanel(title="Events", config=fl.LogConfig(topic_to_render=LOG_TOPIC, show_name=True))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=velocity), fl.SplitItem(content=swing),
        fl.SplitItem(content=solve), fl.SplitItem(content=cpu)])
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3, content=three_dee()), fl.SplitItem(proportion=1, content=log)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=left), fl.SplitItem(proportion=2, content=right)]))


APP_PANEL_TYPE = {"ThreeDee": "3D", "Plot": "Plot", "Log": "RosOut"}
"""The SDK's panel type -> the Foxglove app's panel id prefix (its 3D panel is `3D!...`, its
Log panel `RosOut!...`)."""


def app_layout(layout: fl.Layout) -> dict[str, Any]:
    """The layout as the Foxglove app exports and imports it ("Import from file"): panel
    configs by id (`configById`, a custom title as `foxglovePanelTitle`) and the split tree as
    nested binary splits (`first`, `second`, `direction`, `splitPercentage`). The SDK's own JSON
    (`Layout.to_json()`) is what its notebook widget takes, not the app's import."""
    sdk = json.loads(layout.to_json())
    config: dict[str, dict[str, Any]] = {}

    def tree(node: dict[str, Any]) -> str | dict[str, Any]:
        if node["type"] == "panel":
            kind = APP_PANEL_TYPE[node["panelType"]]
            pid = f"{kind}!rig{len(config)}"
            config[pid] = dict(node.get("config") or {})
            if node.get("title"):
                config[pid]["foxglovePanelTitle"] = node["title"]
            return pid
        if node["type"] == "split":
            return split(node["items"], node["direction"])
        raise ValueError(f"layout: no app form for a {node['type']!r} container")

    def split(items: list[dict[str, Any]], direction: str) -> str | dict[str, Any]:
        if len(items) == 1:
            return tree(items[0]["content"])
        weights = [float(it.get("proportion", 1)) for it in items]
        first = tree(items[0]["content"])  # ids in reading order
        return {"direction": direction, "first": first, "second": split(items[1:], direction),
                "splitPercentage": round(100 * weights[0] / sum(weights), 3)}

    root = tree(sdk["content"])
    return {"configById": config, "globalVariables": sdk.get("variables") or {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}, "layout": root}


def layout_json() -> str:
    """docs/foxglove/layout.json: the shipped layout in the app's import form."""
    return json.dumps(app_layout(make_layout()), indent=2) + "\n"


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else LAYOUT_PATH
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(layout_json())
    print(f"written: {out}")
