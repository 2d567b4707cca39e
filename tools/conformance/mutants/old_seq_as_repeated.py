"""Mutant: a seq behind the reference (Δ = 129…255, read as a negative jump) is taken for
a replay and answered REPEATED_SEQ, without resynchronising (P7.4 broken for half the
range: a master that restarted never gets back in sequence)."""

import sys

from mrowa.firmware.protocol import commands as C
from mrowa.tools.conformance.mutants.base import main


def patch(ep):
    sequence = ep._sequence

    def signed(seq):
        if ep.expected_seq is not None and (seq - ep.expected_seq + 1) & 0xFF > 128:
            return C.Result.REPEATED_SEQ          # the broken rule
        return sequence(seq)
    ep._sequence = signed


if __name__ == "__main__":
    sys.exit(main("old_seq_as_repeated", patch))
