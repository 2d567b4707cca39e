"""Mutant: a joint target exactly at an end of its joint's range is refused OUT_OF_RANGE
(P4.7 broken: the ranges are closed intervals, docs/geometry.md)."""

import math
import sys

from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import OutOfRange
from mrowa.tools.conformance.mutants.base import main


def patch(ep):
    check = ep._check_reach

    def open_interval(cmd):
        if isinstance(cmd, C.JointTargets) and ep.geometry is not None:
            for q, (lo, hi) in zip((cmd.q1_deg, cmd.q2_deg, cmd.q3_deg), ep.geometry.joint_ranges_rad):
                if round(q * 100) in (round(math.degrees(lo) * 100), round(math.degrees(hi) * 100)):
                    raise OutOfRange("request: JOINT_TARGETS: at the end of a range")   # the broken rule
        check(cmd)
    ep._check_reach = open_interval


if __name__ == "__main__":
    sys.exit(main("range_ends_refused", patch))
