"""The only test of the mutation run (tools/mutation.py): each leg case of the
conformance suite against the built-in leg node, in this process (mutmut's trampolines
see only calls made here), windowed coupling. A mutant is killed when a case fails."""

import pytest

from mrowa.cluster.options import RunOptions
from mrowa.tools.conformance import leg_cases, runner
from mrowa.tools.conformance.nodeproc import LocalNode


def _local(leg, cfg):
    return LocalNode(leg, RunOptions.read(cfg), runner.QUANTUM_NS)


@pytest.mark.parametrize("name", [c.name for c in leg_cases.CASES])
def test_case(name):
    (r,), _ = runner.run_leg(names=[name], node_factory=_local)
    assert r.passed, r.messages
