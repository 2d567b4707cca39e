"""MRÓWA position-packet protocol (docs/protocol.md), a sigrok protocol decoder stacked
on sigrok's `spi` decoder: each frame with its leg, command, sequence, fields and CRC.

sigrok loads this folder as the decoder `mrowa` (`mrowa trace install` puts it in
sigrok's decoder path); mrowa's own tests read frames.py alone, where sigrokdecode does
not exist."""

try:
    import sigrokdecode  # noqa: F401  (only inside sigrok)
except ImportError:
    pass
else:
    from .pd import Decoder  # noqa: F401
