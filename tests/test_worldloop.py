"""The world's loop (mrowa/cluster/worldloop.py): the order of its phases is free only
where nothing read later depends on it."""

import json

import numpy as np
import pytest

from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
from mrowa.cluster.worldloop import WorldLoop
from mrowa.plant.imu.truth import TruthLog

# what a run's summary says of the wall clock, not of the run
WALL = {"world_wall_s", "wall_s", "rtf", "loop_rtf", "startup_s", "cpu_s", "sync_efficiency",
        "world_phase_us", "world_cpu_us", "world_loop_cpu_s", "nodes"}


def test_a_truth_horizon_hides_the_records_from_it_on():
    log = TruthLog(capacity=8)
    for k in range(5):
        log.append(k * 1000, [k, 0, 0], [0, 0, 0], [0, 0, 0])
    times = np.array([0, 1500, 2000, 4000, 9000])
    assert log.at(times)[:, 0].tolist() == [0, 1, 2, 4, 4]
    log.horizon_ns = 2000                    # the physics had written up to 1000 then
    assert log.at(times)[:, 0].tolist() == [0, 1, 1, 1, 1]
    log.horizon_ns = 2001
    assert log.at(times)[:, 0].tolist() == [0, 1, 2, 2, 2]
    log.horizon_ns = 0
    with pytest.raises(LookupError):
        log.at(times)


class BusInPlace(WorldLoop):
    """The reference order: each transfer completed inside the physics' own loop, as the
    physics reaches its time, and the IMU flushed after each quantum, reading the truth as
    it is then (no horizon needed)."""

    def _physics(self, t0, t1):
        world, q = self.world, self.quantum
        step = world.step_arrays

        def stepping(torque):
            c = world.t_ns
            if self.in_flight:
                self._complete_in_flight(c)
            out = step(torque)
            if self.imu is not None:
                self.imu.flush(c + q)
            return out

        world.step_arrays = stepping
        try:
            super()._physics(t0, t1)
        finally:
            del world.step_arrays
        self.bus_behind = None               # done already


def _run(cls, opts, raw=False):
    r = inprocess.loop(opts, loop_class=cls).run()
    if raw:
        return r
    # as text: NaN (no map after 2 s) is then equal to itself
    return json.dumps({k: v for k, v in r.items() if k not in WALL}, sort_keys=True, default=str)


@pytest.mark.parametrize("coupling", ["windowed", "tight"])
def test_the_bus_trailing_the_physics_is_the_bus_in_place_bit_for_bit(coupling):
    """The world completes a window's transfers and flushes the IMU once the next
    window's ADVANCEs are out (beside the legs' ticks): the same run, bit errors, the IMU's
    answers and the attitude it gives the master and all, as completing them in the
    physics' loop. The default course (the IMU on CS6), 2 s with bit errors."""
    opts = RunOptions(seed=5, ber=1e-3, duration_s=2.0, coupling=coupling)
    trailing, in_place = _run(WorldLoop, opts), _run(BusInPlace, opts)
    r = json.loads(trailing)
    assert r["imu"]["bursts"] > 100 and r["attitude_ticks"] > 0
    assert r["ledger"]["totals"]["corrupted_rejected"] > 0
    assert trailing == in_place


def test_the_frame_log_written_beside_the_legs_has_every_transfer_in_order(tmp_path):
    """The world writes a window's resolved transfers to the traces with its trailing bus
    (and the rest at the end), not as the master's verdicts arrive: the same frames.jsonl
    as the bus in the physics' loop writing each at once, one line per transfer."""
    files = {}
    for cls in (WorldLoop, BusInPlace):
        out = tmp_path / cls.__name__
        out.mkdir()
        r = _run(cls, RunOptions(seed=5, ber=1e-3, duration_s=1.0, out_dir=str(out)), raw=True)
        files[cls] = (out / "frames.jsonl").read_bytes()
    lines = files[WorldLoop].decode().splitlines()
    ledger = r["ledger"]
    assert len(lines) == (sum(leg["miso"]["frames"] for leg in ledger["legs"])
                          + ledger["imu"]["miso"]["frames"])
    times = [json.loads(line)["t_ns"] for line in lines]
    assert times == sorted(times) and times[-1] > 900_000_000
    assert files[WorldLoop] == files[BusInPlace]


def test_the_loops_wall_time_leaves_out_the_files_written_at_the_end(tmp_path, monkeypatch):
    """world_wall_s, and with it the loop RTF, is the loop's: the ground truth and the
    plots that --out writes once the loop is over are not in it."""
    import time

    from mrowa.cluster.runsetup import RunSetup
    began = []
    write_outputs = RunSetup.write_outputs

    def timed(self, *args, **kwargs):
        began.append(time.monotonic())
        return write_outputs(self, *args, **kwargs)
    monkeypatch.setattr(RunSetup, "write_outputs", timed)
    lp = inprocess.loop(RunOptions(duration_s=0.5, out_dir=str(tmp_path)))
    r = lp.run()
    assert len(began) == 1 and r["files"]
    assert 0 < r["world_wall_s"] <= began[0] - lp.wall0
