"""Mutant: SET_GAINS sets every joint's gains whatever its joint mask (P5.6 broken)."""

import dataclasses
import sys

from mrowa.firmware.protocol import commands as C
from mrowa.tools.conformance.mutants.base import main


def patch(ep):
    on_command = ep.on_command

    def every_joint(cmd):
        if isinstance(cmd, C.SetGains):
            cmd = dataclasses.replace(cmd, joints=0b111)     # the broken rule
        on_command(cmd)
    ep.on_command = every_joint


if __name__ == "__main__":
    sys.exit(main("gains_all_joints", patch))
