"""The master's error policy for the leg links (issue 5, docs/protocol.md).

Every gait tick each leg gets an absolute foot target, so a rejected or lost frame needs
no retransmission: the next tick's target supersedes it. A leg whose answers are bad
(silent, failing the CRC, the wrong leg, rejecting our frames) for K consecutive ticks
is declared failed: the master stops walking, holds, and reports the leg.
"""

from __future__ import annotations

from dataclasses import dataclass, field

GOOD, BAD = "good", "bad"

# why the master halted the walk (DONE_MASTER carries it to the world)
HALT_LINK = 1                  # a leg's answers were bad for K gait ticks in a row
HALT_OVERCURRENT = 2           # a leg's joint kept tripping its overcurrent protection


@dataclass
class LegHealth:
    leg: int
    consecutive_bad: int = 0
    total_bad: int = 0
    last_reason: str = ""


@dataclass
class ErrorPolicy:
    k_ticks: int = 5
    legs: dict[int, LegHealth] = field(default_factory=lambda: {i: LegHealth(i) for i in range(1, 7)})
    failed: list[tuple[int, str]] = field(default_factory=list)   # (leg, reason), in order

    def record(self, leg: int, ok: bool, reason: str = "") -> bool:
        """One tick's verdict on one leg's link. Returns True when the leg has just
        crossed the K-tick threshold."""
        h = self.legs[leg]
        if ok:
            h.consecutive_bad = 0
            return False
        h.consecutive_bad += 1
        h.total_bad += 1
        h.last_reason = reason
        if h.consecutive_bad == self.k_ticks:
            self.failed.append((leg, reason))
            return True
        return False

    @property
    def tripped(self) -> bool:
        return bool(self.failed)
