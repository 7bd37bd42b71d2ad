"""The Foxglove layout shipped in subgoal_bringup/config/foxglove_layout.json, built with foxglove-sdk's
`foxglove.layouts` (so it follows the app's layout schema rather than hand-written JSON).

    python tools/foxglove_layout.py            # print it
    python tools/foxglove_layout.py --write    # write the shipped file
    python tools/foxglove_layout.py --check    # exit 1 when the shipped file is out of date (a test runs this)

Left: the 3D view in `map` (map, coverage, scan, robot poses, objects with their id labels - not the
payload JSON namespace -, the executive's markers, the driver's and the explorer's paths, the tf
tree). Right: the camera (`/camera/image_raw/compressed`: the JPEG frames the bridge makes at a few Hz,
not the 0.9 MB raw ones), and the explorer's and executive's states as they change.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "ros_ws" / "src" / "subgoal_bringup" / "config" / "foxglove_layout.json"


def build() -> str:
    import foxglove.layouts as fl

    topics: dict[str, object] = {
        "/map": fl.BaseRendererRosOccupancyGridTopicSettings(visible=True, color_mode="map", draw_behind=True),
        "/exploration/coverage": fl.BaseRendererRosOccupancyGridTopicSettings(visible=True, color_mode="costmap",
                                                                             alpha=0.35),
        "/scan": fl.BaseRendererLaserScanTopicSettings(visible=True),
        "/robot_pose": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#2ca02c"),
        "/sim/robot_pose": fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#7f7f7f"),
        "/objects": fl.BaseRendererRosMarkerTopicSettings(
            visible=True, namespaces={"objects": fl.BaseRendererRosMarkerNamespaceSettings(visible=True),
                                      "objects_label": fl.BaseRendererRosMarkerNamespaceSettings(visible=True),
                                      "objects_info": fl.BaseRendererRosMarkerNamespaceSettings(visible=False)}),
        "/sim/objects": fl.BaseRendererRosMarkerTopicSettings(visible=False),
        "/executive/markers": fl.BaseRendererRosMarkerTopicSettings(visible=True),
        "/driver/path": fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.02),
        "/exploration/path": fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.02),
    }
    three_d = fl.ThreeDeePanel(title="map", config=fl.ThreeDeeConfig(
        follow_tf="map", fixed_frame="map", follow_mode="follow-none", topics=topics))  # type: ignore[arg-type]
    camera = fl.ImagePanel(title="camera", config=fl.ImageConfig(
        image_mode=fl.ImageModeConfig(image_topic="/camera/image_raw/compressed")))  # JPEG made by the bridge
    states = fl.StateTransitionsPanel(title="state", config=fl.StateTransitionsConfig(paths=[
        fl.StateTransitionsSeries(value="/exploration/state.data", label="explorer"),
        fl.StateTransitionsSeries(value="/executive/state.data", label="executive"),
        fl.StateTransitionsSeries(value="/driver/status.data", label="driver"),
    ]))
    events = fl.RawMessagesPanel(title="executive events", config=fl.RawMessagesConfig(
        topic_path="/executive/events.data"))
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=2, content=camera),
                                                         fl.SplitItem(proportion=1, content=states),
                                                         fl.SplitItem(proportion=1, content=events)])
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=2, content=three_d),
                                                                         fl.SplitItem(proportion=1, content=right)]))
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true")
    mode.add_argument("--check", action="store_true")
    a = ap.parse_args(argv)
    text = build()
    if a.write:
        SHIPPED.write_text(text, encoding="utf-8")
    elif a.check:
        if not SHIPPED.is_file() or SHIPPED.read_text(encoding="utf-8") != text:
            print(f"{SHIPPED}: out of date: run python tools/foxglove_layout.py --write", file=sys.stderr)
            return 1
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
