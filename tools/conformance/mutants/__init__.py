"""Mutant leg nodes: the built-in leg node with one protocol rule broken, each a program
that speaks the node link (`python -m mrowa.tools.conformance.mutants.NAME --config ...
--socket ... --leg N`). The suite must fail each one on a named case; the tests check it.

MUTANTS maps the mutant's module name to the case that must catch it.
"""

import shlex
import sys

MUTANTS = {
    "ignores_crc": "bad_crc",
    "ignores_seq": "repeated_seq",
    "never_times_out": "watchdog",
    "answers_current": "pipelined",
    "half_applies_truncated": "truncated",
    # issue 16: rules the suite probed at one value only, or not at all
    "old_seq_as_repeated": "seq_deltas",
    "wrong_seq_feeds_watchdog": "watchdog_fed_by",
    "gains_all_joints": "gains_mask_bits",
    "range_ends_refused": "joint_range_bounds",
    "watchdog_late": "watchdog_timing",
    "padding_unchecked_empty": "padding_bytes",
    "no_streaming": "streaming",
    "no_touchdown": "touchdown_floor",
}


def command(name: str) -> str:
    """The --node COMMAND that starts mutant `name`."""
    if name not in MUTANTS:
        raise KeyError(name)
    return (f"{shlex.quote(sys.executable)} -m mrowa.tools.conformance.mutants.{name} "
            "--config {config} --socket {socket} --leg {leg}")
