"""The scene of docs/extending.md ("Adding a scene"): a page of declarations, run by the Runner."""

import json

import numpy as np
import pytest

from gouge_warp.config import Param
from gouge_warp.scenarios.base import Observable, Phase, Scene
from gouge_warp.scenarios.building import box
from gouge_warp.scenarios.runner import run_scene


class PressedPair(Scene):
    """Two square subgrains stacked on a fixed floor, pressed by a lid moving down."""

    name = "pressed-pair"
    scene_params = [
        Param("side", 20e-6, "m", 0, None, "side of each square subgrain"),
        Param("lid_velocity", 0.05, "m/s", 0, 100, "downward velocity of the lid"),
        Param("press_depth", 50e-9, "m", 0, None, "lid travel after it touches the stack"),
        Param("record_depth", 2e-9, "m", 0, None, "lid travel between records"),
    ]
    common_overrides = dict(k_n=1e15, k_t=1e15, snapshot_every=0, vtk=False, device="cpu")
    observables = (
        Observable("time", "s", lambda s: s.state.time),
        Observable("lid_force", "N/m", lambda s: s.lid_force),
    )
    phases = (
        Phase("approach", "the lid moves down at lid_velocity", ends=lambda s: s.lid_force > 0),
        Phase("press", "the lid goes on down for press_depth", enter=lambda s: s.touched()),
    )

    def build(self, builder, sample) -> None:
        a, gap = self.config["side"], 2e-9
        builder.add_body(box(0.0, 0.0, a, a), name="lower square")
        builder.add_body(box(0.0, a + gap, a, 2 * a + gap), name="upper square")
        builder.add_wall(box(-a, -a, 2 * a, 0.0), name="floor")
        self.lid = builder.add_wall(box(-a, 2 * a + 2 * gap, 2 * a, 3 * a), motion="velocity",
                                    velocity=(0.0, -self.config["lid_velocity"]), name="lid")
        builder.set_domain(-2 * a, -2 * a, 3 * a, 4 * a)

    def record_travel(self):
        return self.config["record_depth"], self.config["lid_velocity"]

    def lid_height(self) -> float:
        return float(self.state.body_q.numpy()[self.lid, 1])

    def measure(self) -> None:
        self.lid_force = float(self.state.body_f_last.numpy()[self.lid, 1])  # the stack pushes it up

    def touched(self) -> None:
        self.touch_height = self.lid_height()

    def done(self) -> bool:
        return self.phase == "press" and self.touch_height - self.lid_height() >= self.config["press_depth"]

    def summary(self, series) -> dict:
        return dict(final_lid_force=float(series.array("lid_force")[-1]))


def test_a_new_scene_runs_through_the_runner(tmp_path):
    scene = PressedPair(PressedPair.configure())
    summary = run_scene(scene, tmp_path / "run", progress=False)
    data = np.genfromtxt(tmp_path / "run" / "series.csv", delimiter=",", names=True)
    touch = int(np.argmax(data["lid_force"] > 0))
    pressed = data["lid_force"][touch:]
    # one record per record_depth of lid travel: press_depth / record_depth records after the touch
    assert len(pressed) - 1 == round(50e-9 / 2e-9)
    # the stack is squeezed further at every record: its reaction only grows
    assert np.all(np.diff(pressed) > 0)
    assert summary["final_lid_force"] == pytest.approx(pressed[-1], rel=1e-9)
    assert json.loads((tmp_path / "run" / "series_units.json").read_text()) == {"time": "s", "lid_force": "N/m"}
