"""The sigrok side: takes the `spi` decoder's TRANSFER (one chip-select period's MOSI and
MISO bytes) and annotates the frame in each direction (frames.py has the protocol)."""

import sigrokdecode as srd

from . import frames


class Decoder(srd.Decoder):
    api_version = 3
    id = 'mrowa'
    name = 'MRÓWA'
    longname = 'MRÓWA position-packet protocol'
    desc = 'Master ↔ leg frames of the MRÓWA hexapod (docs/protocol.md).'
    license = 'mit'
    inputs = ['spi']
    outputs = []
    tags = ['Embedded/industrial']
    options = (
        {'id': 'leg', 'desc': 'Leg on this chip-select (CS0..CS5 = legs 1..6)',
         'default': 1, 'values': (1, 2, 3, 4, 5, 6)},
        {'id': 'crc', 'desc': 'Frame CRC (P3)', 'default': frames.DEFAULT_CRC,
         'values': tuple(frames.CRCS)},
    )
    annotations = (
        ('request', 'Request (MOSI frame)'),
        ('response', 'Response (MISO frame)'),
        ('field', 'Field'),
        ('crc-ok', 'CRC ok'),
        ('crc-bad', 'CRC bad'),
    )
    annotation_rows = (
        ('requests', 'Requests', (0,)),
        ('responses', 'Responses', (1,)),
        ('fields', 'Fields', (2,)),
        ('crcs', 'CRC', (3, 4)),
    )

    def __init__(self):
        self.reset()

    def reset(self):
        pass

    def start(self):
        self.out_ann = self.register(srd.OUTPUT_ANN)

    def decode(self, ss, es, data):
        if data[0] != 'TRANSFER':
            return
        mosi, miso = data[1], data[2]
        leg, crc = int(self.options['leg']), self.options['crc']
        for row, words, parse in ((0, mosi, frames.request), (1, miso, frames.response)):
            if not words:
                continue
            frame = bytes(w.val for w in words)
            d = parse(frame, leg, crc)
            self.put(words[0].ss, words[-1].es, self.out_ann, [row, [d['text']]])
            n = frames.DATA_BYTES
            if len(words) == frames.frame_len(crc) and len(words) > n:
                self.put(words[n].ss, words[-1].es, self.out_ann,
                         [3 if d['crc_ok'] else 4, ['CRC ok' if d['crc_ok'] else 'CRC BAD']])
            if 'seq' in d:
                self.put(words[2].ss, words[2].es, self.out_ann, [2, ['seq %d' % d['seq']]])
