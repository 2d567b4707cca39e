"""Mutant: no touchdown rule: a foot on the ground is driven to any target below it, and a
move under way is not cut short when the switch closes (P5.3.2 broken)."""

import sys

from mrowa.tools.conformance.mutants.base import main


def firmware(fw):
    foot_target = fw.foot_target

    def no_floor(*a, **k):
        fw._touch_z_mm = None                     # the broken rule: no floor
        return foot_target(*a, **k)
    fw.foot_target = no_floor
    fw._stop_at_touchdown = lambda: None


if __name__ == "__main__":
    sys.exit(main("no_touchdown", firmware=firmware))
