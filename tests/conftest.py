"""What every test shares: the outside tools a few tests need, no wall-clock deadlines
in hypothesis, each test in its own folder, and the runs shared by several test modules
(each is costly: run once per session)."""

import os
import shutil

import pytest
from hypothesis import HealthCheck, settings

from mrowa.cluster.options import RunOptions
from mrowa.host import twin

# The outside tools the tests use (README.md, "Set up and run"); .ci/run installs them.
TOOLS = {
    "sigrok-cli": ("the VCD decode check (tests/test_bus_trace.py)", "apt-get install sigrok-cli"),
    "chromium": ("the dashboard's browser test (tests/test_host_dashboard_browser.py)",
                 "apt-get install chromium chromium-driver"),
    "tshark": ("the pcap dissector's check (tests/test_bus_decoders.py)", "apt-get install tshark"),
}

# Hypothesis times each example (200 ms by default) and its data generation: wall-clock
# bounds that trip on a loaded machine and say nothing about the code. Off for all.
settings.register_profile("mrowa", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("mrowa")


def under_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("true", "1")


def needs_tool(name: str) -> str:
    """The path of outside tool `name`. Missing, the test skips, loudly (`-rs` prints the
    reason), on a user's machine, and fails under CI=true, where .ci/run installs it."""
    path = shutil.which(name)
    if path:
        return path
    what, install = TOOLS.get(name, ("a test", f"install {name}"))
    why = f"{name.upper()} IS NOT INSTALLED, so {what} did not run ({install}; .ci/run does it)"
    if under_ci():
        pytest.fail(f"CI=true and {why}", pytrace=False)
    pytest.skip(why)


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "needs_tool(name): the test runs outside tool `name` (tests/conftest.py: "
        "needs_tool); missing, it skips, or fails under CI=true")


@pytest.hookimpl(tryfirst=True)           # before the test's fixtures start anything
def pytest_runtest_setup(item):
    for mark in item.iter_markers("needs_tool"):
        for name in mark.args:
            needs_tool(name)


@pytest.fixture(autouse=True)
def _in_own_folder(tmp_path, monkeypatch):
    """Each test runs in its own temporary folder, so whatever it or the code under test
    writes to a relative path (MuJoCo's MUJOCO_LOG.TXT, a stray output) lands there, never
    in the checkout or another test's folder."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="session")
def default_course(tmp_path_factory):
    """The whole default course (flat, the 20 mm step, the 10° ramp, the plateau) in the
    in-process twin with the host link, its files in a folder of its own: the same run
    as `mrowa run --out DIR`, bit for bit (tests/test_cluster.py)."""
    out = tmp_path_factory.mktemp("default_course")
    return twin.run(RunOptions(out_dir=str(out))), out


# costly module- or session-scoped runs, shared by several tests: fixture -> xdist group
SHARED_RUNS = {"default_course": "default-course",
               "builtin_run": "conformance-builtin",          # tests/test_conformance.py
               "corrupted": "uart-corrupted"}                 # tests/test_host_mapping.py


def pytest_collection_modifyitems(config, items):
    """Under `-n 2` (pyproject.toml), the tests of one costly shared run go to one worker,
    so the run is made once."""
    for item in items:
        names = getattr(item, "fixturenames", ())
        for fixture, group in SHARED_RUNS.items():
            if fixture in names:
                item.add_marker(pytest.mark.xdist_group(group))
                break
