"""Touch one point on the box floor with the left tool's tip (within 4 mm), without pressing."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import Task, TaskView, contact_force, jaw_geoms, xyz

RADIUS = 0.004  # m
PRESS_N = 1.0


class PointTouch(Task):
    name = "point_touch"
    description = "Touch the green point with the left tool's tip."
    cutoff_time = 10.0
    event_kinds = ("touch", "press")

    def objects_xml(self) -> str:
        return ('<body name="point" mocap="true" pos="0 0 -1"><geom name="point" type="cylinder" size="0.004 0.0005" '
                'contype="0" conaffinity="0" rgba="0.1 0.9 0.2 1"/></body>')

    def tools(self) -> tuple[int, ...]:
        return (0,)

    def state_names(self) -> list[str]:
        return xyz("point") + xyz("tip")

    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        port = view.port(0)
        self.point = np.array([port[0] + rng.uniform(0.0, 0.02), port[1] + rng.uniform(-0.01, 0.01), 0.0005])
        view.data.mocap_pos[view.model.body("point").mocapid[0]] = self.point
        self.touched = False
        self.pressing = False
        self._floor = {view.model.geom("box/floor").id}

    def observe(self, view: TaskView) -> np.ndarray:
        return np.concatenate([self.point, view.tool_tip(0)])

    def update(self, view: TaskView) -> float:
        d = float(np.linalg.norm(view.tool_tip(0) - self.point))
        if not self.touched and d <= RADIUS:
            self.touched = True
            self.emit("touch", 0)
        force = contact_force(view.model, view.data, jaw_geoms(view.model, "left"), self._floor)
        if force > PRESS_N and not self.pressing:
            self.emit("press", 0)
        self.pressing = force > PRESS_N
        return self.reward(distance=-d / 0.05, touched=float(self.touched))

    def success(self, view: TaskView) -> bool:
        return self.touched

    def metrics(self, view: TaskView) -> dict[str, float]:
        return {"distance_m": float(np.linalg.norm(view.tool_tip(0) - self.point)), "touched": float(self.touched)}

