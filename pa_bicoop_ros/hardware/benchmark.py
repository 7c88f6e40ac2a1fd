"""`pa-bicoop bench bus`: the driver cycle each real bus can carry, measured on the simulated bus's timing model.

For each bus (I2C at 100 and 400 kHz, serial at 115200 baud) both arms sit on timed simulated
buses on one stepped clock that only the bus transactions move, so the figures are the bus's
share of a cycle (the host's computing comes on top). `sequential`: each arm read servo by
servo, one arm after the other, then both written (the driver before issue #19); `cycle`: the
driver's own cycle run back to back (servo requests on both buses before the answers, so the
settle times overlap), and the write rate it measures.
"""

from __future__ import annotations

import argparse

import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES, load_cell
from pa_bicoop_ros.control.safety import SafetyLayer
from pa_bicoop_ros.hardware.bimanual_driver import BimanualDriver
from pa_bicoop_ros.hardware.bus_timing import BusTiming
from pa_bicoop_ros.hardware.dofbot_arm import DofbotArm
from pa_bicoop_ros.hardware.simulated_bus import SimulatedServoBus, SteppedClock
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

BUSES = ("i2c@100000", "i2c@400000", "serial@115200")
CYCLES = 50


def bus_benchmark(args: argparse.Namespace) -> dict[str, float]:
    cell = load_cell()
    kinematics = CellKinematics(cell)
    figures: dict[str, float] = {}
    for spec in BUSES:
        clock = SteppedClock()
        timing = BusTiming.parse(spec)
        arms = {side: DofbotArm.from_arm_config(
            SimulatedServoBus(clock=clock, sleep=clock.sleep, timing=timing), cell.arms[side]) for side in ARM_SIDES}
        driver = BimanualDriver(arms, SafetyLayer(cell, kinematics))
        starts = []
        for _ in range(CYCLES):
            starts.append(clock.now)
            driver.cycle(clock.now)
        name = spec.replace("@", "_")
        figures[f"{name}_cycle_ms"] = float(np.median(np.diff(starts))) * 1e3
        figures[f"{name}_write_rate_hz"] = driver.bus_statistics()["write_rate_hz"]
        begin = clock.now
        measured = [arms[side].read_positions() for side in ARM_SIDES]
        for side, positions in zip(ARM_SIDES, measured):
            arms[side].command(positions, driver.write_rate.typical_interval_s)
        figures[f"{name}_sequential_cycle_ms"] = (clock.now - begin) * 1e3
    return figures
