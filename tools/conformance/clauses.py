"""The numbered clauses of docs/protocol.md (tests/test_conformance_report.py checks this
list against the document), so the report can say which are covered and which are not."""

SPEC_CLAUSES = (
    "P1.1", "P1.2", "P1.3", "P1.4", "P1.5",
    "P2.1", "P2.2", "P2.2.1", "P2.3", "P2.4",
    "P3.1", "P3.2", "P3.3",
    "P4.1", "P4.2", "P4.3", "P4.4", "P4.5", "P4.6", "P4.7", "P4.8", "P4.9", "P4.10",
    "P5.1", "P5.2", "P5.3", "P5.3.1", "P5.3.2", "P5.4", "P5.5", "P5.6", "P5.6.1", "P5.7", "P5.8",
    "P5.9",
    "P5.10", "P5.11",
    "P6.1", "P6.2", "P6.3", "P6.4", "P6.5", "P6.5.1", "P6.5.2",
    "P7.1", "P7.2", "P7.3", "P7.4", "P7.5", "P7.6",
    "P8.1", "P8.2", "P8.3", "P8.4", "P8.5", "P8.6",
    "P9.1", "P9.2", "P9.3", "P9.4",
    "P10", "P11",
    "P12.1", "P12.2", "P12.3",
)

# Why a clause has no case of its own: not a leg node's observable behaviour.
NOT_A_NODE_CLAUSE = {
    "P1.1": "bus topology",
    "P1.2": "SPI mode and timing: the wire's (bus/spi.py tests)",
    "P2.2.1": "rounding below the encoder's resolution: tests/test_spec_docs.py",
    "P3.2": "the default CRC's Hamming distance: tests/test_crc_hd.py",
    "P3.3": "CRC bit order: tests/test_crc_bursts.py",
    "P4.8": "the master's checks: exercised by P12",
    "P4.9": "the master's matching: exercised by P12",
    "P7.1": "the master's counter: the harness keeps it",
    "P9.1": "emulator fault chain",
    "P9.2": "emulator ledger",
    "P9.3": "emulator traces",
    "P9.4": "emulator pcap: tests/test_bus_decoders.py",
    "P11": "tools",
}
