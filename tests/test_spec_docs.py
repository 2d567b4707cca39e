"""The spec's numbers against the code (issue 16): where docs/protocol.md and the code
disagreed (P1.5's frame period and CS gap, P8.1's watchdog, P9.1's fault keys,
docs/host-link.md H9's buttons), a test now reads both; and P2.2.1's rounding of the
reported angles, which a black-box case cannot see below the encoder's resolution."""

from __future__ import annotations

import re
from pathlib import Path

from mrowa.bus import faults
from mrowa.cluster import worldloop
from mrowa.cluster.leg_node import LegProcess
from mrowa.cluster.options import RunOptions
from mrowa.firmware.master.central import MasterSettings
from mrowa.firmware.protocol import slave
from mrowa.host.dashboard.feed import BUTTONS
from mrowa.scenario import default

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _clause(doc: str, name: str) -> str:
    """The text of one bullet clause, `- **NAME...` up to the next bullet at its level."""
    text = (DOCS / doc).read_text("utf-8")
    m = re.search(rf"^- \*\*{re.escape(name)}[ *].*?(?=^- \*\*|^## |\Z)", text, re.S | re.M)
    assert m, name
    return " ".join(m.group(0).split())


def test_p1_5_frame_period_and_gaps_are_the_code_s():
    text = _clause("protocol.md", "P1.5")
    tick_ms = MasterSettings().gait_tick_ns / 1e6
    assert default().master.gait_tick_ns == MasterSettings().gait_tick_ns
    assert f"{tick_ms:g} ms by default" in text
    assert f"{worldloop.FRAME_GAP_NS / 1000:g} µs of CS high between two transfers" in text
    assert f"{worldloop.IMU_GAP_NS / 1000:g} µs of CS high after each" in text


def test_p8_1_watchdogs_are_the_code_s():
    text = _clause("protocol.md", "P8.1")
    s = MasterSettings()
    assert f"{slave.DEFAULT_WATCHDOG_MS} ms at power-on" in text
    assert s.watchdog_ms == 10 * s.gait_tick_ns // 1_000_000
    assert f"master sets {s.watchdog_ms} ms, ten gait ticks" in text


def test_p9_1_names_every_fault_key_and_only_stuck_at_has_no_p():
    text = _clause("protocol.md", "P9.1")
    for kind, keys in faults._PARAMS.items():
        assert f"`{kind}`" in text, kind
        for key in keys:                 # in the prose or the TOML example
            assert re.search(rf"\b{key}\b", text), (kind, key)
    with_p = {k for k, keys in faults._PARAMS.items() if "p" in keys}
    assert with_p == {"bit_slip", "truncate", "misroute", "drop"}
    assert "`stuck_at`" in text and "no `p`" in text


def test_h9_lists_the_dashboard_s_buttons():
    text = (DOCS / "host-link.md").read_text("utf-8")
    h9 = text[text.index("## H9."):]
    rows = re.findall(r"^  \| [^|]+ \| `(\w+)` \|", h9, re.M)
    assert rows == list(BUTTONS)


def test_p2_2_1_reported_angles_round_ties_to_even_and_clamp():
    """Counts ≡ 64 (mod 128) are exact half hundredths of a degree (360/4096 = 1125/128
    hundredths a count): 64 → 562.5 → 562, −1216 → −10687.5 → −10688."""
    p = LegProcess(1, RunOptions())
    fw = p.node.firmware
    fw.position[:] = [64, -1216, 65]
    p.slave._sync_state()
    assert p.slave.endpoint.state.q_cdeg == (562, -10688, 571)
    fw.position[:] = [2047, -2048, 0]
    p.slave._sync_state()
    assert p.slave.endpoint.state.q_cdeg == (17991, -18000, 0)
