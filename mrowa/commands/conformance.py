"""`mrowa conformance`: check a leg-node implementation against docs/protocol.md over
the node link (docs/conformance.md). Exit 0 only if every case passes."""

from __future__ import annotations

from pathlib import Path

from mrowa.commands.common import add_json, leg_number, output_file, print_json, say_wrote, seed_value
from mrowa.errors import CheckFailed, InputError


def register(sub) -> None:
    p = sub.add_parser("conformance", help="check a leg node against the protocol spec",
                       description="Run the protocol conformance suite against a leg node "
                                   "(the built-in one by default) over the node link, and "
                                   "the master-side error-policy cases.")
    p.add_argument("--node", metavar="COMMAND",
                   help="program to test; placeholders {socket} {leg} {config} (also in "
                        "MROWA_SOCKET, MROWA_LEG, MROWA_CONFIG); split with shlex, no shell")
    p.add_argument("--leg", type=leg_number, default=1, help="leg number the node plays (1..6)")
    p.add_argument("--seed", type=seed_value, default=1, help="run seed (default 1)")
    p.add_argument("--case", action="append", metavar="NAME",
                   help="run only this case (repeatable)")
    p.add_argument("--coupling", choices=("windowed", "tight"), default="windowed",
                   help="the node link's coupling (docs/node-link.md): windowed, up to 10 ms "
                        "an ADVANCE_LEG_WINDOW (the default), or tight, 1 ms an ADVANCE_LEG")
    p.add_argument("--no-master", action="store_true", help="skip the master-side cases")
    p.add_argument("--junit", metavar="FILE", help="write JUnit XML here")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    add_json(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from mrowa.tools.conformance import report, runner
    output_file("--junit", args.junit)             # checked first, even with --list
    if args.list:
        ids = runner.all_case_ids()
        if args.json:
            print_json([{"case": n, "clause": c} for n, c in ids])
        else:
            for n, c in ids:
                print(f"{c:7} {n}")
        return 0
    if args.case:
        known = {n for n, _ in runner.all_case_ids()}
        for n in args.case:
            if n not in known:
                raise InputError(f"argument --case: unknown case {n!r} (see --list)")
    junit_path = Path(args.junit) if args.junit else None
    if args.node is not None and not args.node.strip():
        raise InputError("argument --node: empty command")
    result = runner.run_all(args.node, leg=args.leg, seed=args.seed,
                            master=not args.no_master, names=args.case, coupling=args.coupling)
    if junit_path is not None:
        report.write_junit(result, junit_path)
    if args.json:
        print_json(report.to_json(result))
    else:
        print(report.table(result))
    if junit_path is not None:
        say_wrote(junit_path, args.json)
    if not result.passed:
        failed = [c.name for c in result.cases if not c.passed]
        raise CheckFailed(f"{len(failed)} of {len(result.cases)} cases failed: {', '.join(failed)}")
    return 0
