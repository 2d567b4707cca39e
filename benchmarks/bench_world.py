"""World (MuJoCo) cost per quantum: the cluster's physics budget."""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from mrowa.plant import terrain as T
from mrowa.plant.mechanics import LegDrive
from mrowa.plant.world import World

RUNS = 7
QUANTA = 1000
KP, KD = 5.0, 0.2
# CPU time of this process, configurations taken round-robin run by run: on a shared
# two-core machine wall time and back-to-back blocks mostly measure the neighbours.
# The median of the runs is reported.


class _Case:
    def __init__(self, name: str, world: World, note: str, mode: str = "standing"):
        self.name, self.world, self.note, self.mode = name, world, note, mode
        self.k = 0
        self.times: list[float] = []
        world.reset()
        self.states = world.leg_states()
        self.wave = np.zeros((6, 3))
        self.run(200)                    # warm up: caches, contacts settled

    def run(self, n: int) -> None:
        w = self.world
        q, qd, ref = w._q, w._qd, w.neutral_q_rad
        if self.mode == "standing":
            for _ in range(n):
                w.step_arrays(KP * (ref - q) - KD * qd)
        elif self.mode == "waving":     # femurs ±0.3 rad, tripods in antiphase: feet lift and land
            for _ in range(n):
                self.k += 1
                self.wave[:, 1] = 0.3 * np.sin(self.k * 2e-3 * np.pi + np.arange(6) * np.pi)
                w.step_arrays(KP * (ref + self.wave - q) - KD * qd)
        elif self.mode == "wrapper":
            for _ in range(n):
                drives = [LegDrive(KP * (ref[i] - s.q_rad) - KD * s.qd_rad_s)
                          for i, s in enumerate(self.states)]
                self.states = w.step(drives)
        elif self.mode == "truth":
            for _ in range(n):
                w.ground_truth()

    def timed(self) -> None:
        t0 = time.process_time()
        self.run(QUANTA)
        self.times.append((time.process_time() - t0) / QUANTA * 1e6)


def run():
    cases = [
        _Case("step_arrays, default terrain, standing", World(),
              "1 ms quantum = 1 timestep; 6 feet on grid nodes: 36 contacts"),
        _Case("step_arrays, default terrain, legs waving", World(),
              "feet lift and land: the walking case", mode="waving"),
        _Case("step (LegDrive/LegMechanicalState wrapper)", World(), "convenience path",
              mode="wrapper"),
        _Case("step_arrays, flat 10 mm floor", World(terrain=T.flat(10.0, 600.0)), "standing"),
        _Case("step_arrays, default terrain in 5 mm cells",
              World(terrain=dataclasses.replace(T.default(), cell_mm=5.0)),
              "standing; more prisms under each foot"),
        _Case("step_arrays, 2 ms quantum", World(quantum_ns=2_000_000),
              "standing; 2 timesteps per quantum"),
        _Case("ground_truth()", World(), "kinematics, margin, terrain under the feet", mode="truth"),
    ]
    for _ in range(RUNS):
        for c in cases:
            c.timed()
    return [(c.name, statistics.median(c.times), "µs/quantum" if c.mode != "truth" else "µs/call",
             f"{c.note}; median of {RUNS}×{QUANTA}") for c in cases]


if __name__ == "__main__":
    for r in run():
        print(r)
