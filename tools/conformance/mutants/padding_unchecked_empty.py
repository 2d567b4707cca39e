"""Mutant: the padding of a command without payload (NOP, HOLD, RESET, EMERGENCY_STOP, …)
is not checked (P4.6 broken for half the commands): such a frame with nonzero padding is
obeyed."""

import sys

from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.frames import DATA_BYTES, HEADER_BYTES, request_data_id
from mrowa.tools.conformance.mutants.base import main


def patch(ep):
    receive = ep.receive

    def lax(frame, t_ns):
        if len(frame) == ep.codec.frame_len and frame[1] == 0:
            try:
                code = C.Cmd(frame[3])
            except ValueError:
                code = None
            if code is not None and C.PAYLOAD_LEN[code] == 0:
                did = request_data_id(ep.leg)
                if ep.codec.seal(did, frame[:DATA_BYTES]) == frame:    # genuine: clear the padding
                    frame = ep.codec.seal(did, frame[:HEADER_BYTES].ljust(DATA_BYTES, b"\0"))
        return receive(frame, t_ns)
    ep.receive = lax


if __name__ == "__main__":
    sys.exit(main("padding_unchecked_empty", patch))
