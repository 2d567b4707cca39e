"""What every mutant shares: the built-in leg node's process, with one patch applied to
its protocol endpoint (or, for a rule of the leg firmware, to the firmware) before it
connects."""

from __future__ import annotations

import argparse
import os
from typing import Callable

from mrowa.bus import nodelink
from mrowa.cluster import noderuntime
from mrowa.cluster.leg_node import LegProcess
from mrowa.firmware.protocol.slave import LegEndpoint


def main(name: str, patch: Callable[[LegEndpoint], None] | None = None,
         argv: list[str] | None = None, firmware: Callable[[object], None] | None = None) -> int:
    p = argparse.ArgumentParser(prog=f"mrowa.tools.conformance.mutants.{name}")
    noderuntime.add_link_arguments(p)
    p.add_argument("--leg", type=int, required=True, choices=range(1, 7))
    args = p.parse_args(argv)
    proc = LegProcess(args.leg, noderuntime.options(args))
    if patch is not None:
        patch(proc.slave.endpoint)
    if firmware is not None:
        firmware(proc.node.firmware)        # firmware/leg/servo.py LegFirmware
    proc.slave._load()                  # the power-on response through the patched endpoint
    hello = nodelink.Hello(nodelink.KIND_LEG, args.leg, proc.frame_len, os.getpid())
    return noderuntime.serve(noderuntime.link(args), hello, proc.on_welcome, proc.on_advance)
