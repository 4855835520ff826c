"""docs/foxglove-layout.json: built with foxglove-sdk's layout model, on the recording's
topics and fields.  Regenerate with ``python -m tests.daemon.test_foxglove_layout``."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import foxglove.layouts as fl

from drivers.records import GpsFix, TruthState
from fusion.pose import Pose
from recorder import topics

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"

ERROR_SCRIPT = """\
// Position error of the fused pose against the truth channel (simulated drives and
// their replays; RTK-imported drives): north and east in metres, with the pose's sigmas.
import { Input } from "./types.ts";

type Output = {
  north_error_m: number;
  east_error_m: number;
  sigma_north_m: number;
  sigma_east_m: number;
};

export const inputs = ["/pose", "/truth"];
export const output = "/foxglove_script/pose_error";

const EARTH_RADIUS_M = 6371000;
let truth: { lat_rad: number; lon_rad: number } | undefined;

export default function script(event: Input<"/pose"> | Input<"/truth">): Output | undefined {
  const message = event.message as any;
  if (event.topic === "/truth") {
    truth = message;
    return undefined;
  }
  if (truth === undefined) {
    return undefined;
  }
  return {
    north_error_m: (message.lat_rad - truth.lat_rad) * EARTH_RADIUS_M,
    east_error_m: (message.lon_rad - truth.lon_rad) * EARTH_RADIUS_M * Math.cos(truth.lat_rad),
    sigma_north_m: message.sigma_north_m,
    sigma_east_m: message.sigma_east_m,
  };
}
"""


def _plot(title: str, *series: tuple[str, str]) -> fl.PlotPanel:
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=value, label=label) for value, label in series],
            show_legend=True,
        ),
    )


def layout() -> fl.Layout:
    pose, error = topics.POSE, "/foxglove_script/pose_error"
    locations = [topics.POSE_LOCATION, topics.location("gps"), topics.TRUTH_LOCATION]
    map_panel = fl.MapPanel(
        title="map: fused pose, GPS, truth",
        config=fl.MapConfig(
            follow_topic=topics.POSE_LOCATION,
            layer="map",
            zoom_level=18,
            topic_colors=dict(zip(locations, ("#1f77b4", "#ff7f0e", "#2ca02c"), strict=True)),
        ),
    )
    errors = _plot(
        "position error vs truth, and 1-sigma (m)",
        (f"{error}.north_error_m", "north error"),
        (f"{error}.east_error_m", "east error"),
        (f"{pose}.sigma_north_m", "sigma north"),
        (f"{pose}.sigma_east_m", "sigma east"),
    )
    sigmas = _plot(
        "filter sigmas and GPS age",
        (f"{pose}.sigma_vel_n", "sigma vel north (m/s)"),
        (f"{pose}.sigma_vel_e", "sigma vel east (m/s)"),
        (f"{pose}.sigma_heading_rad", "sigma heading (rad)"),
        (f"{pose}.gps_age_s", "GPS age (s)"),
    )
    raw = [
        fl.RawMessagesPanel(title=topic, config=fl.RawMessagesConfig(topic_path=topic))
        for topic in (pose, topics.record("gps", GpsFix), topics.STATUS)
    ]
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=2, content=map_panel),
                fl.SplitItem(
                    proportion=2,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[fl.SplitItem(content=errors), fl.SplitItem(content=sigmas)],
                    ),
                ),
                fl.SplitItem(
                    proportion=1,
                    content=fl.TabContainer(
                        tabs=[fl.TabItem(title=p.title or "", content=p) for p in raw]
                    ),
                ),
            ],
        ),
        user_scripts={"pose_error": fl.UserScript(name="pose error", source_code=ERROR_SCRIPT)},
    )


def text() -> str:
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


def test_shipped_layout_is_the_one_built_here() -> None:
    assert LAYOUT.read_text() == text(), "regenerate: python -m tests.daemon.test_foxglove_layout"


def test_layout_names_only_recorded_topics_and_fields() -> None:
    fields = {
        topics.POSE: {f.name for f in dataclasses.fields(Pose)},
        topics.TRUTH: {f.name for f in dataclasses.fields(TruthState)},
    }
    shipped = LAYOUT.read_text()
    for topic, name in re.findall(r'"(/pose|/truth)\.(\w+)"', shipped):
        assert name in fields[topic], f"{topic}.{name}"
    for topic in re.findall(r'"(/[\w/]+)"', shipped):
        if not topic.startswith("/foxglove_script"):
            known = topic in topics.FIXED or topics.port_of(topic) is not None
            assert known, topic
    assert "lat_rad" in fields[topics.TRUTH] and "sigma_north_m" in fields[topics.POSE]


if __name__ == "__main__":
    LAYOUT.write_text(text())
