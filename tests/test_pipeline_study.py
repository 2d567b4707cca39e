"""tools/pipeline_study.py: the pipelined window's emulation on the hosted twin."""

import pytest

from mrowa.cluster.options import RunOptions
from mrowa.host import twin
from mrowa.tools import pipeline_study
from mrowa.tools.coupling_study import WALKS


def test_without_the_lag_the_emulation_is_the_plain_run_bit_for_bit(tmp_path):
    """The emulation's plumbing (the legs' windows built and handed over by the study,
    the state passed through its correction) leaves a run with no lag as it was: what the
    lag changes is all that changes."""
    sc = tmp_path / "flat.toml"
    sc.write_text(WALKS["flat"])
    plain = twin.run(RunOptions(scenario_path=str(sc), seed=1, duration_s=3.0)).result
    row = pipeline_study.pipelined_point({"walk": "flat", "seed": 1, "lag": 0, "duration_s": 3.0})
    assert row["digest"] == plain["digest"]


@pytest.mark.parametrize("contact", pipeline_study.CONTACT)
def test_the_pipelined_walk_is_another_run_and_walks(contact):
    lagged = pipeline_study.pipelined_point({"walk": "flat", "seed": 1, "duration_s": 3.0,
                                             "contact": contact})
    plain = pipeline_study.pipelined_point({"walk": "flat", "seed": 1, "lag": 0, "duration_s": 3.0})
    assert lagged["digest"] != plain["digest"]
    assert lagged["problems"] == [] and lagged["falls"] == 0
    assert lagged["distance_m"] > 0.03                  # it set off


def test_the_lockstep_rule_keeps_the_windows_near_a_touchdown_out_of_the_pipeline():
    """--lockstep-mm: a window that starts with a foot near the ground and its switch
    open, or with a switch changing, runs as the plain run would; the rest are pipelined.
    A wider zone keeps more windows out; the run is neither the plain one nor the fully
    pipelined one."""
    walk = {"walk": "flat", "seed": 1, "duration_s": 3.0}
    plain = pipeline_study.pipelined_point({**walk, "lag": 0})
    every = pipeline_study.pipelined_point(walk)
    near = pipeline_study.pipelined_point({**walk, "lockstep_mm": 5.0})
    wide = pipeline_study.pipelined_point({**walk, "lockstep_mm": 50.0})
    assert every["pipelined_share"] > 0.99
    assert 0.0 < wide["pipelined_share"] < near["pipelined_share"] < 1.0
    assert len({plain["digest"], every["digest"], near["digest"]}) == 3
    assert near["problems"] == [] and near["falls"] == 0 and near["distance_m"] > 0.03


@pytest.mark.parametrize("argv, named", [(["--lockstep-mm", "-1"], "--lockstep-mm"),
                                         (["--lockstep-mm", "nan"], "--lockstep-mm"),
(["--walks", "course"], "--walks"),
                                         (["--walks", "flat,hop"], "--walks"),
                                         (["--seeds", "x"], "--seeds"),
                                         (["--start-mm", "900"], "--start-mm"),
                                         (["--start-mm", ""], "nothing to run")])
def test_bad_arguments_exit_2_naming_them(argv, named, capsys):
    assert pipeline_study.main(argv) == 2
    assert named in capsys.readouterr().err
