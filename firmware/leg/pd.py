"""The position loop, after OpenServo's pid.c (which is a PD): P on the position error
outside a deadband, D on (seek velocity - measured velocity), gains in 8.8 fixed point,
the output clamped to ±PWMPER. Integer arithmetic, as on the HCS12.

Units: error in encoder counts; velocities in VEL_SCALE-ths of a count per servo tick.
"""

from __future__ import annotations

from mypy_extensions import mypyc_attr

from .peripherals import PWMPER

VEL_SCALE = 16        # velocity fixed point: 1/16 count per tick


@mypyc_attr(native_class=False)    # patched by tests (mrowa/native.py compiles the module)
class PD:
    __slots__ = ("kp_q8", "kd_q8", "deadband_counts", "limit")

    # the gains unannotated: set_gains checks them itself (compiled, mrowa/native.py, an
    # annotation would refuse a wrong type first, with another error)
    def __init__(self, kp_q8, kd_q8, deadband_counts, limit: int = PWMPER):
        self.set_gains(kp_q8, kd_q8, deadband_counts)
        self.limit = limit

    def set_gains(self, kp_q8, kd_q8, deadband_counts) -> None:
        for name, v, hi in (("kp_q8", kp_q8, 0xFFFF), ("kd_q8", kd_q8, 0xFFFF),
                            ("deadband_counts", deadband_counts, 255)):
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= hi:
                raise ValueError(f"{name} must be an integer 0..{hi}, got {v!r}")
        self.kp_q8, self.kd_q8, self.deadband_counts = kp_q8, kd_q8, deadband_counts

    def output(self, error_counts: int, velocity_error: int) -> int:
        """Signed drive, -limit..limit (PWM duty with the direction as its sign)."""
        db = self.deadband_counts
        if -db <= error_counts <= db:
            error_counts = 0
        acc = error_counts * self.kp_q8 + velocity_error * self.kd_q8
        # shift the magnitude so + and - round alike (an arithmetic >> floors)
        out = acc >> 8 if acc >= 0 else -((-acc) >> 8)
        lim = self.limit
        if out > lim:
            return lim
        if out < -lim:
            return -lim
        return out
