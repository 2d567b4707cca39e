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


@pytest.mark.parametrize("argv, named", [(["--walks", "course"], "--walks"),
                                         (["--walks", "flat,hop"], "--walks"),
                                         (["--seeds", "x"], "--seeds"),
                                         (["--start-mm", "900"], "--start-mm"),
                                         (["--start-mm", ""], "nothing to run")])
def test_bad_arguments_exit_2_naming_them(argv, named, capsys):
    assert pipeline_study.main(argv) == 2
    assert named in capsys.readouterr().err
