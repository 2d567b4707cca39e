"""The bus between the master and the legs (DESIGN.md §4): spi (the wire), faults (the
injector chain), ledger (every frame in one class), trace (frames.jsonl, bus.vcd),
nodelink (the lockstep messages between the world and the nodes: docs/node-link.md)."""
