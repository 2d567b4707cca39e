"""`make figures`: the docs' tables of measured figures, re-made by the code that makes them.

A figure in a doc is a block between two comments, which a reader of the rendered page
does not see:

    <!-- figure exact-weights: python -m mrowa.tools.figures exact-weights -->
    | crc | HD | … |
    <!-- /figure -->

and every NAME such a block names is in FIGURES below: what it runs (the same code path
as the command the doc shows beside it) and how the result becomes the block's text.

    python -m mrowa.tools.figures                  # re-make every figure, rewrite the blocks
    python -m mrowa.tools.figures NAME …           # only those
    python -m mrowa.tools.figures --check          # exit 1 naming the blocks that differ

Deterministic figures come back the same byte for byte; a block that changes says the
code or the docs moved (`git diff docs/` shows how).
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- figure (?P<name>[a-z0-9-]+): [^\n]*-->\n)(?P<body>.*?)(<!-- /figure -->)", re.S)


@dataclass(frozen=True)
class Figure:
    doc: str                       # the doc holding its block, relative to the repo
    make: Callable[[], str]        # the block's text, ending in a newline
    about: str


# -- exact weights and P_ud at the protocol length (docs/experiments.md §1) --------------

EXACT_CRCS = ("none", "CRC-8/SMBUS", "CRC-8/AUTOSAR", "CRC-8/SAE-J1850", "CRC-16/XMODEM",
              "CRC-16/ARC", "CRC-16/OPENSAFETY-B", "CRC-16/EN-13757", "CRC-32/ISO-HDLC")
SLOW_EXACT = {"CRC-32/ISO-HDLC"}   # its dual streamed (--slow-exact; cached on disk)


def exact_rows(crcs=EXACT_CRCS, ber: float = 1e-3) -> list[dict]:
    from mrowa.tools.experiments import crc_experiment as ce
    from mrowa.tools.experiments.montecarlo import PROTOCOL_DATA_BITS
    rows = []
    for name in crcs:
        pts = ce.make_points([name], [ber], PROTOCOL_DATA_BITS,
                             ge=None, frames=0, codec_frames=0, strat_samples=0, seed=1,
                             exact_only=True, slow_exact=name in SLOW_EXACT)
        rows.append(ce.crc_point(pts[0]))
    return rows


def exact_table(rows: list[dict]) -> str:
    from mrowa.firmware.protocol.crc import DEFAULT_NAME, lookup
    out = ["| crc | HD | first A_w | P_ud(1e-3) |", "|---|---|---|---|"]
    for r in rows:
        spec = lookup(r["crc"])
        label = spec.name
        if spec.width:
            label += f" (0x{spec.poly:0{spec.width // 4}X}{', default' if spec.name == DEFAULT_NAME else ''})"
        if spec.name in SLOW_EXACT:
            label = f"{spec.name} (`--slow-exact`)"
        hd = str(r["hd"])
        if r["hd"] == 2 or spec.name == DEFAULT_NAME:   # the weak ones, and the protocol's
            hd = f"**{hd}**"
        first = ", ".join(f"A{w}={a}" for w, a in r["first_weights"])
        out.append(f"| {label} | {hd} | {first} | {r['exact_pud']:.4g} |")
    return "\n".join(out) + "\n"


FIGURES: dict[str, Figure] = {
    "exact-weights": Figure("docs/experiments.md", lambda: exact_table(exact_rows()),
                            "exact weights and P_ud of the catalogue at 120 data bits"),
}


def blocks(text: str) -> list[re.Match]:
    return list(BLOCK.finditer(text))


def remake(names: list[str], check: bool = False, root: Path = ROOT) -> list[str]:
    """Re-make the named figures; rewrite their blocks (or, with check, only compare).
    Returns the names whose block changed."""
    changed = []
    for name in names:
        fig = FIGURES[name]
        path = root / fig.doc
        text = path.read_text(encoding="utf-8")
        found = [m for m in blocks(text) if m.group("name") == name]
        if len(found) != 1:
            raise SystemExit(f"{path}: figure {name}: {len(found)} blocks, not one")
        m = found[0]
        body = fig.make()
        if body != m.group("body"):
            changed.append(name)
            if not check:
                path.write_text(text[:m.start("body")] + body + text[m.end("body"):], encoding="utf-8")
    return changed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrowa.tools.figures", description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", metavar="NAME", help=f"figures to re-make (default all: {', '.join(FIGURES)})")
    p.add_argument("--check", action="store_true", help="compare only; exit 1 if a block differs")
    args = p.parse_args(argv)
    unknown = [n for n in args.names if n not in FIGURES]
    if unknown:
        print(f"{p.prog}: error: argument NAME: unknown figure {unknown[0]!r} (known: {', '.join(FIGURES)})",
              file=sys.stderr)
        return 2
    changed = remake(args.names or list(FIGURES), check=args.check)
    for name in changed:
        print(f"{'differs' if args.check else 'rewrote'}: {name} ({FIGURES[name].doc})")
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
