"""Mutant: every FOOT_TARGET segment ends at rest; no stream is ever continued (P5.3.1
broken)."""

import sys

from mrowa.tools.conformance.mutants.base import main


def firmware(fw):
    foot_target = fw.foot_target

    def at_rest(*a, **k):
        fw._last_foot = None                      # the broken rule: no previous target
        return foot_target(*a, **k)
    fw.foot_target = at_rest


if __name__ == "__main__":
    sys.exit(main("no_streaming", firmware=firmware))
