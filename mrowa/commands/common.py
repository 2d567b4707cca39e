"""Small helpers the subcommands share."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from mrowa.errors import InputError


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=None, separators=(", ", ": "))
    sys.stdout.write("\n")


def say_wrote(path, json_out: bool = False) -> None:
    """Every file a command writes is named: `wrote PATH`, on stdout, or on stderr when
    stdout carries --json."""
    import sys
    print(f"wrote {path}", file=sys.stderr if json_out else sys.stdout)


def add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")


def leg_number(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"leg must be an integer 1..6, got {text!r}") from None
    if not 1 <= n <= 6:
        raise argparse.ArgumentTypeError(f"leg must be 1..6, got {n}")
    return n


def finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def non_negative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {v}")
    return v


def format_table(headers: list[str], rows: list[list[Any]]) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def seed_value(text: str) -> int:
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= v < 2**63:
        raise argparse.ArgumentTypeError(f"seed must be in [0, 2^63), got {v}")
    return v


def positive_number(unit: str):
    """An argparse type: a finite number > 0, in `unit` (named in the error)."""
    def parse(text: str) -> float:
        v = finite_float(text)
        if v <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0 {unit}, got {text}")
        return v
    parse.__name__ = f"positive_{unit}"
    return parse


def sim_seconds(text: str) -> float:
    """An argparse type: a simulated duration, > 0 and at most MAX_SIM_S (a day)."""
    from mrowa.config import MAX_SIM_S
    v = finite_float(text)
    if not 0 < v <= MAX_SIM_S:
        raise argparse.ArgumentTypeError(f"must be > 0 and <= {MAX_SIM_S:g} s (a day), got {text}")
    return v


def bounded(parse, lo: float, hi: float, unit: str = ""):
    """An argparse type: `parse(text)`, then within [lo, hi] (named in the error)."""
    def check(text: str):
        v = parse(text)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be within [{lo:g}, {hi:g}]{unit}, got {text}")
        return v
    check.__name__ = getattr(parse, "__name__", "value")
    return check


def output_file(arg: str, path: str | None, suffixes: tuple[str, ...] = ()) -> None:
    """Check, before anything runs, that `path` can be written as a file: its folder
    exists, it is not a folder itself, and (with `suffixes`) its name ends in one of them.
    Nothing is created; an InputError names the argument."""
    import os
    if path is None:
        return
    if not path:
        raise InputError(f"argument {arg}: empty file name")
    if suffixes and not path.lower().endswith(suffixes):
        raise InputError(f"argument {arg}: expected a {' or '.join(suffixes)} file name, got {path!r}")
    if os.path.isdir(path):
        raise InputError(f"argument {arg}: {path} is a folder, not a file")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError(f"argument {arg}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"argument {arg}: folder {folder} is not writable")


def output_dir(arg: str, path: str | None) -> None:
    """Check that `path` is a folder that exists, or one that can be made in a folder that
    does (its parent must exist: a typo in a parent is not made into a tree of folders).
    Nothing is created here."""
    import os
    if path is None:
        return
    if not path:
        raise InputError(f"argument {arg}: empty folder name")
    p = os.path.abspath(path)
    if os.path.exists(p):
        if not os.path.isdir(p):
            raise InputError(f"argument {arg}: {path} exists and is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(f"argument {arg}: folder {path} is not writable")
        return
    parent = os.path.dirname(p)
    if not os.path.isdir(parent):
        raise InputError(f"argument {arg}: folder {parent} does not exist (to make {path})")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"argument {arg}: folder {parent} is not writable (to make {path})")
