"""Mutant: the receive watchdog fires one control tick (1 ms) late (P8.2 broken by a tick:
the timeout counted from the tick after the last good frame)."""

import sys

from mrowa.firmware.protocol import commands as C
from mrowa.tools.conformance.mutants.base import main


def patch(ep):
    def poll(t_ns):
        ep._latch_state()
        if (ep.watchdog_ms and ep.last_rx_ns is not None and not ep.watchdog_fired
                and t_ns - ep.last_rx_ns >= (ep.watchdog_ms + 1) * 1_000_000):   # the broken rule
            ep.watchdog_fired = True
            ep.latched |= C.Flag.WATCHDOG
            ep.on_command(C.WatchdogTimeout(t_ns))
            return True
        return False
    ep.poll = poll


if __name__ == "__main__":
    sys.exit(main("watchdog_late", patch))
