"""The Foxglove layout for the live view and the logs (``docs/foxglove/layout.json``).

Built with ``foxglove.layouts`` (the SDK's layout types, so the JSON is what the app
imports): a 3-D panel with the mission path, the reference point, the flown trail and the
vehicle; plots of ‖e‖ against ε_s, of τ with the dwell countdown, and of d̂; the current
segment's row of the check as a table; the events.

    python -m gcs_regulator.log.layout > docs/foxglove/layout.json
"""

from __future__ import annotations


def layout():
    import foxglove.layouts as fl

    def plot(title: str, series: list[tuple[str, str]]):
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(
                paths=[
                    fl.PlotSeries(value=v, label=label, timestamp_method="receiveTime") for v, label in series
                ],
                show_legend=True,
                legend_display="floating",
                x_axis_val="timestamp",
                is_synced=True,
            ),
        )

    scene = fl.ThreeDeePanel(
        title="path, reference, trail, vehicle (frame nwu)",
        config=fl.ThreeDeeConfig(
            follow_tf="nwu",
            topics={
                "/mission/path": fl.BaseRendererPosesTopicSettings(
                    visible=True, type="line", line_width=0.05, gradient=("#4e98e2ff", "#4e98e2ff")
                ),
                "/vehicle/trail": fl.BaseRendererPosesTopicSettings(
                    visible=True, type="line", line_width=0.04, gradient=("#f5a623ff", "#f5a623ff")
                ),
                "/mission/reference": fl.BaseRendererPoseTopicSettings(
                    visible=True, type="axis", axis_scale=0.5
                ),
                "/vehicle/pose": fl.BaseRendererPoseTopicSettings(
                    visible=True, type="arrow", arrow_scale=(1.0, 0.2, 0.2), color="#e24e4eff"
                ),
            },
            camera_state=fl.ThreeDeeCameraState(distance=40.0, perspective=True, phi=60.0),
        ),
    )
    error = plot(
        "output error |e| against eps_s (m)",
        [("/regulator/dwell.error_norm_m", "|e|"), ("/regulator/dwell.permissible_error_m", "eps_s")],
    )
    dwell = plot(
        "tau and the dwell countdown (s)",
        [
            ("/regulator/tick.tau", "tau"),
            ("/regulator/dwell.dwell_remaining_s", "dwell remaining"),
            ("/regulator/dwell.t_in_segment_s", "time in segment"),
        ],
    )
    d_hat = plot(
        "disturbance estimate d_hat (m/s^2, NWU)",
        [
            ("/regulator/tick.d_hat_m_s2[0]", "north"),
            ("/regulator/tick.d_hat_m_s2[1]", "west"),
            ("/regulator/tick.d_hat_m_s2[2]", "up"),
        ],
    )
    table = fl.TablePanel(
        title="the current segment's check", config=fl.TableConfig(topic_path="/check/segment")
    )
    events = fl.RawMessagesPanel(config=fl.RawMessagesConfig(topic_path="/events", default_expanded=True))

    def col(*panels, proportions=None):
        props = proportions or [1] * len(panels)
        return fl.SplitContainer(
            direction="column", items=[fl.SplitItem(proportion=p, content=c) for p, c in zip(props, panels)]
        )

    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=col(scene, table, proportions=[3, 1])),
                fl.SplitItem(proportion=2, content=col(error, dwell, d_hat, events)),
            ],
        )
    )


def layout_json() -> str:
    """The layout as the JSON file Foxglove imports (indented, one trailing newline)."""
    import json

    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    import sys

    sys.stdout.write(layout_json())
