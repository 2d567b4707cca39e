"""`mrowa trace`: the bus's decoders for the tools people read traces with: sigrok's
protocol decoder `mrowa` for bus.vcd (stacked on its `spi`) and Wireshark's dissector for
bus.pcap (docs/protocol.md P9.3, P9.4)."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from mrowa.errors import OutputError
from mrowa.outfiles import describe, replacing

SIGROK_FILES = ("__init__.py", "frames.py", "pd.py")


def default_sigrok_dir() -> Path:
    """Where libsigrokdecode looks for a user's decoders: $XDG_DATA_HOME (or
    ~/.local/share)/libsigrokdecode/decoders."""
    data = os.environ.get("XDG_DATA_HOME") or os.path.join(Path.home(), ".local", "share")
    return Path(data) / "libsigrokdecode" / "decoders"


def default_wireshark_dir() -> Path:
    """Wireshark's and tshark's personal Lua plugins: ~/.local/lib/wireshark/plugins."""
    return Path.home() / ".local" / "lib" / "wireshark" / "plugins"


def register(sub) -> None:
    p = sub.add_parser("trace", help="install the bus's decoders for sigrok and Wireshark",
                       description="The bus traces' decoders: sigrok's `mrowa` (bus.vcd, "
                                   "from `mrowa run --out DIR --vcd`) and Wireshark's "
                                   "(bus.pcap, from `--pcap`).")
    s = p.add_subparsers(dest="trace_command", metavar="ACTION")
    s.required = True
    q = s.add_parser("install", help="copy both decoders where sigrok-cli and tshark find them")
    q.add_argument("--sigrok-dir", metavar="DIR", default=None,
                   help=f"sigrok's decoder folder (default {default_sigrok_dir()})")
    q.add_argument("--wireshark-dir", metavar="DIR", default=None,
                   help=f"Wireshark's plugin folder (default {default_wireshark_dir()})")
    q.set_defaults(func=run_install)


def _folder(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(describe(path, e)) from None
    return path


def _copy(src, dst: Path) -> None:
    data = src.read_bytes()
    with replacing(dst) as tmp:
        Path(tmp).write_bytes(data)
    print(f"wrote {dst}")


def run_install(args) -> int:
    sigrok = Path(args.sigrok_dir) if args.sigrok_dir else default_sigrok_dir()
    wireshark = Path(args.wireshark_dir) if args.wireshark_dir else default_wireshark_dir()
    decoder = resources.files("mrowa.bus.sigrok.mrowa")
    lua = resources.files("mrowa.bus.wireshark") / "mrowa.lua"
    folder = _folder(sigrok / "mrowa")
    for name in SIGROK_FILES:
        _copy(decoder / name, folder / name)
    _copy(lua, _folder(wireshark) / "mrowa.lua")
    print("sigrok-cli -I vcd -i bus.vcd -P spi:clk=SCLK:mosi=MOSI:miso=MISO:cs=CS0,mrowa:leg=1; "
          "tshark -r bus.pcap")
    return 0
