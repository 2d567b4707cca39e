"""Foot-switch debouncing: an integrating counter sampled every servo tick. The
debounced state changes only after the raw input has agreed with it for `ticks`
samples net, so contact bounce (a few ms of chatter on make and break) is ignored."""

from __future__ import annotations

from mypy_extensions import mypyc_attr


@mypyc_attr(native_class=False)    # patched by tests (mrowa/native.py compiles the module)
class Debounce:
    __slots__ = ("ticks", "_count", "state")

    def __init__(self, ticks: int, state: bool = False):
        if ticks < 1:
            raise ValueError(f"debounce ticks must be >= 1, got {ticks}")
        self.ticks = ticks
        self.state = state
        self._count = ticks if state else 0

    def sample(self, raw: bool) -> bool:
        c = self._count
        if raw:
            if c < self.ticks:
                c += 1
                if c == self.ticks:
                    self.state = True
        elif c > 0:
            c -= 1
            if c == 0:
                self.state = False
        self._count = c
        return self.state
