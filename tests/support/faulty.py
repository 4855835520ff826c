"""Navigators that fail on purpose, handed to the filter stage through its factory.

``FaultyNavigators(config, model, faults=("raise", "nan"), after=100)`` is a navigator
factory: its i-th navigator fails as ``faults[i]`` says from its ``after + 1``-th pose
on, the navigators after those are sound (so a test sees the stage recover).
``"raise"`` raises the ``ValueError`` a square root of a negative variance raised,
``"nan"`` returns a pose whose position and a sigma are NaN.  Subclasses, not patches:
the stage knows only the factory.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from fusion.config import FilterConfig
from fusion.navigator import Navigator
from fusion.pose import Pose
from fusion.sensor_model import SensorModel

Fault = Literal["raise", "nan"]


class FaultyNavigator(Navigator):
    def __init__(
        self,
        config: FilterConfig,
        sensor_model: SensorModel,
        fault: Fault,
        after: int,
        record: bool = False,
    ) -> None:
        super().__init__(config, sensor_model, record=record)
        self.fault, self.after, self.poses = fault, after, 0

    def pose(self) -> Pose | None:
        pose = super().pose()
        if pose is None:
            return None
        self.poses += 1
        if self.poses <= self.after:
            return pose
        if self.fault == "raise":
            raise ValueError("math domain error")
        return dataclasses.replace(pose, north_m=math.nan, lat_rad=math.nan, sigma_vel_n=math.nan)


@dataclasses.dataclass
class FaultyNavigators:
    config: FilterConfig
    sensor_model: SensorModel
    faults: tuple[Fault, ...]  # of the first navigators, in order
    after: int = 100  # sound poses of each faulty navigator before it fails
    record: bool = False  # keep epochs for the smoother
    made: int = 0

    def __call__(self) -> Navigator:
        config, model, record = self.config, self.sensor_model, self.record
        self.made += 1
        if self.made <= len(self.faults):
            return FaultyNavigator(config, model, self.faults[self.made - 1], self.after, record)
        return Navigator(config, model, record=record)
