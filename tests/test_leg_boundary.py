"""The firmware boundary (DESIGN §5): the leg firmware reaches its chip only through the
peripherals, so it imports nothing from the plant; the node accepts numpy times."""

import ast
from pathlib import Path

import numpy as np
import pytest

import mrowa.firmware.leg as fwleg
from mrowa import geometry
from mrowa.plant.board import LegNode
from mrowa.plant.mechanics import LegMechanicalState


def test_firmware_imports_nothing_physical():
    for path in Path(fwleg.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            for n in names:
                assert "plant" not in n and "pymunk" not in n and "mujoco" not in n, (path.name, n)


def test_firmware_runs_on_any_peripherals():
    """A conformance harness can stand in for the board: four methods and a timer."""
    from mrowa.firmware.leg.servo import LegFirmware

    class Harness:
        def __init__(self):
            self.writes = []

        def pwm_write(self, ch, duty, forward):
            self.writes.append((ch, duty, forward))

        def pwm_disable(self, ch):
            self.writes.append((ch, None, None))

        def atd_read(self, ch):
            return 512

        def encoder_read(self, ch):
            return 2048

        def gpio_foot(self):
            return True

    h = Harness()
    fw = LegFirmware(h, geometry.default().leg(2))
    fw.torque(True)
    fw.joint_targets((0.2, 0.1, -1.5), 10)
    for _ in range(20):
        fw.on_timer()
    duties = [w for w in h.writes if w[1] is not None]
    assert duties and all(0 <= d <= 255 for _, d, _ in duties)
    assert fw.status().foot_contact                  # debounced after 5 ticks


def test_advance_takes_numpy_integers_and_rejects_floats():
    leg = geometry.default().leg(1)
    s = LegMechanicalState(np.zeros(3), np.zeros(3), False)
    node = LegNode(leg, initial=s)
    node.advance(np.int64(1_000_000), s)
    with pytest.raises(ValueError, match="t_end_ns"):
        node.advance(2e6, s)


def test_keypoint_tangents_never_carry_the_seek_past_a_limit():
    import math

    from mrowa.firmware.leg.commands import JointKeypoint
    from mrowa.firmware.leg.servo import LegFirmware

    class Still:
        def pwm_write(self, ch, duty, forward): pass
        def pwm_disable(self, ch): pass
        def atd_read(self, ch): return 512
        def encoder_read(self, ch): return 2048
        def gpio_foot(self): return False

    fw = LegFirmware(Still(), geometry.default().leg(1))
    fw.torque(True)
    # through 79 deg (limit 80) leaving at 20 rad/s, then back to 60: the second cubic
    # would swing well past 80 deg before it turns
    fw.command(JointKeypoint(1, 100.0, math.radians(79.0), 20.0, 20.0))
    fw.command(JointKeypoint(1, 100.0, math.radians(60.0), 0.0, 0.0))
    seeks = []
    for _ in range(250):
        fw.on_timer()
        seeks.append(fw.seek[0])
    assert max(seeks) == fw.max_counts[0]
    assert fw.motion[0].curve.at(130.0)[0] > fw.max_counts[0] + 100    # the curve itself does
