"""Runs shared by several test modules (each is costly: run once per session)."""

import pytest

from mrowa.cluster.options import RunOptions
from mrowa.host import twin


@pytest.fixture(scope="session")
def default_course(tmp_path_factory):
    """The whole default course (flat, the 20 mm step, the 10° ramp, the plateau) in the
    in-process twin with the host link, its files in a folder of its own: the same run
    as `mrowa run --out DIR`, bit for bit (tests/test_cluster.py)."""
    out = tmp_path_factory.mktemp("default_course")
    return twin.run(RunOptions(out_dir=str(out))), out


def pytest_collection_modifyitems(config, items):
    """Under `-n 2` (pyproject.toml), the tests of one costly shared run go to one worker,
    so the run is made once."""
    for item in items:
        if "default_course" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("default-course"))
