"""Mutant: a WRONG_SEQ frame feeds the receive watchdog (P7.5, P8.1 broken: only a frame
that passes the sequence check may)."""

import sys

from mrowa.firmware.protocol import commands as C
from mrowa.tools.conformance.mutants.base import main


def patch(ep):
    receive = ep.receive

    def feeding(frame, t_ns):
        v = receive(frame, t_ns)
        if v.result is C.Result.WRONG_SEQ:
            ep.last_rx_ns = t_ns                  # the broken rule
            ep.watchdog_fired = False
        return v
    ep.receive = feeding


if __name__ == "__main__":
    sys.exit(main("wrong_seq_feeds_watchdog", patch))
