"""What the commands say about time and files (issue 19): a run's wall time up front,
from the pace of its first simulated second, and where its files went or that none were."""

import io

import pytest

from mrowa.cluster import launcher
from mrowa.commands.run import print_summary


@pytest.fixture(scope="module")
def default_summary():
    """A short run's summary, as `mrowa run` prints it (the in-process twin)."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    r = inprocess.run(RunOptions(duration_s=0.2))
    r.update(wall_s=1.0, rtf=0.2, loop_rtf=0.2, startup_s=0.0, sync_efficiency=None)
    return r


def test_the_wall_time_is_said_once_after_the_first_simulated_second(monkeypatch):
    clock = iter([100.0, 100.5, 101.0, 101.5, 102.0, 102.5])   # 0.5 s of wall per report
    monkeypatch.setattr(launcher.time, "monotonic", lambda: next(clock))
    err = io.StringIO()
    monkeypatch.setattr(launcher.sys, "stderr", err)
    bar = launcher.Progress(True)
    for t_ns in (0, 500_000_000, 1_000_000_000, 1_500_000_000, 2_000_000_000):
        bar.update(t_ns, 61_000_000_000)
    said = [line for line in err.getvalue().splitlines() if "to simulate" in line]
    # 1 s simulated in 1 s of wall: RTF 1, 60 s left
    assert said == ["61.0 s to simulate: about 60 s more of wall time at the pace of the "
                    "first simulated second (RTF 1.00)"]
    assert launcher.estimate_line(600_000_000_000, 0, 2.0).endswith("about 5.0 min more of wall "
                                                                  "time at the pace of the first "
                                                                  "simulated second (RTF 2.00)")


def test_a_run_without_out_says_no_file_was_written(default_summary, capsys):
    print_summary({**default_summary, "files": {}})
    assert "no files written (--out DIR writes" in capsys.readouterr().out
    print_summary({**default_summary, "files": {"frames": "/x/frames.jsonl"}})
    out = capsys.readouterr().out
    assert "wrote /x/frames.jsonl" in out and "no files written" not in out
