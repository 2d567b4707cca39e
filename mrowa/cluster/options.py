"""Run options: the scenario and the command-line overrides, as JSON, read by every
process so all of them build the same run. The launcher hands them over in an anonymous
memory file (an inherited descriptor: nothing on disk); the conformance harness writes
run.json for the node under test. Its format is a JSON Schema, mrowa/data/run.schema.json
(docs/node-link.md, "Run options"): checked when the options are written and when a node
reads them."""

from __future__ import annotations

import functools
import json
import os
from dataclasses import asdict, dataclass, fields
from importlib import resources
from pathlib import Path

from mrowa import scenario as scenario_mod
from mrowa.cluster import liveness
from mrowa.errors import InputError

SCHEMA_NAME = "data/run.schema.json"


@functools.cache
def _validator():
    import jsonschema
    schema = json.loads(resources.files("mrowa").joinpath(SCHEMA_NAME).read_text("utf-8"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def schema() -> dict:
    """run.json's JSON Schema (mrowa/data/run.schema.json)."""
    return _validator().schema


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def check_against_schema(raw, where: str) -> None:
    """InputError naming `where` and the first key that breaks the schema."""
    import jsonschema
    err = jsonschema.exceptions.best_match(_validator().iter_errors(raw))
    if err is None:
        return
    key = "/".join(str(k) for k in err.absolute_path)
    if err.validator == "additionalProperties":
        extra = sorted(set(raw) - set(_validator().schema["properties"]))
        raise InputError(f"{where}: key '{extra[0]}': unknown run option")
    at = f"key '{key}'" if key else "run options"
    raise InputError(f"{where}: {at}: {err.message} ({SCHEMA_NAME})")


@dataclass(frozen=True)
class RunOptions:
    scenario_path: str | None = None     # None: the built-in default scenario
    seed: int | None = None              # None: the scenario's seed
    duration_s: float | None = None      # None: the scenario's duration
    ber: float | None = None             # i.i.d. bit errors on every CS, both directions
    crc: str | None = None               # None: the protocol's default CRC
    out_dir: str | None = None
    vcd: bool = False
    pcap: bool = False                   # with out_dir: bus.pcap (docs/protocol.md P9.4)
    realtime: bool = False
    host_port: int | None = None         # the world's Bluetooth bridge on 127.0.0.1 (--dashboard)
    coupling: str | None = None          # "windowed" / "tight"; None: the scenario's [cluster]
    # liveness, wall time (cluster/liveness.py): an answer within deadline_s past the
    # slowest seen, every HELLO within startup_deadline_s
    deadline_s: float = liveness.DEFAULT_GRACE_S
    startup_deadline_s: float = liveness.DEFAULT_STARTUP_S

    def scenario(self) -> scenario_mod.Scenario:
        if self.scenario_path is None:
            return scenario_mod.default()
        return scenario_mod.load(self.scenario_path)

    def validate(self) -> None:
        """Fail before any process starts: the scenario loads, the CRC exists, every
        override is in range (the nodes read the same options and must never meet a
        value the launcher would have refused)."""
        import math
        from mrowa.config import MAX_SIM_S
        self.scenario()
        if self.duration_s is not None and not (math.isfinite(self.duration_s)
                                                and 0 < self.duration_s <= MAX_SIM_S):
            raise InputError(f"argument --duration: must be > 0 and <= {MAX_SIM_S:g} s, "
                             f"got {self.duration_s}")
        if self.seed is not None and not 0 <= self.seed < 2**63:
            raise InputError(f"argument --seed: must be in [0, 2^63), got {self.seed}")
        if self.ber is not None and not (math.isfinite(self.ber) and 0.0 <= self.ber <= 0.5):
            raise InputError(f"argument --ber: must be in [0, 0.5], got {self.ber}")
        if self.host_port is not None and not 0 < self.host_port <= 65535:
            raise InputError(f"run option host_port: must be a port 1..65535, got {self.host_port}")
        if self.coupling is not None:
            from mrowa.scenario import COUPLINGS
            if self.coupling not in COUPLINGS:
                raise InputError(f"argument --coupling: must be one of {', '.join(COUPLINGS)}, "
                                 f"got {self.coupling!r}")
        if self.crc is not None:
            from mrowa.firmware.protocol.crc import lookup
            try:
                lookup(self.crc)
            except InputError as e:
                raise InputError(f"argument --crc: {e}") from None
        for name, v in (("--deadline", self.deadline_s), ("--startup-deadline", self.startup_deadline_s)):
            if not 0.0 < v <= liveness.MAX_DEADLINE_S:        # NaN fails this too
                raise InputError(f"argument {name}: must be a wall time in (0, {liveness.MAX_DEADLINE_S:g}] s, "
                                 f"got {v:g}")

    def to_json(self) -> str:
        """The options as run.json holds them, checked against the schema first."""
        raw = asdict(self)
        check_against_schema(raw, "run options")
        return json.dumps(raw, sort_keys=True)

    def write(self, path: Path) -> None:
        path.write_text(self.to_json())

    def memfd(self) -> int:
        """An anonymous memory file holding the options, for child processes to inherit
        (Linux memfd: gone with the last descriptor, whatever ends the run)."""
        fd = os.memfd_create("mrowa-run-options", os.MFD_CLOEXEC)
        os.write(fd, self.to_json().encode())
        return fd

    @classmethod
    def read_fd(cls, fd: int) -> "RunOptions":
        where = f"run options (descriptor {fd})"
        try:
            size = os.fstat(fd).st_size
            text = os.pread(fd, size, 0).decode()
        except (OSError, UnicodeDecodeError) as e:
            raise InputError(f"{where}: cannot read: {e}") from None
        return cls.parse(text, where)

    @classmethod
    def read(cls, path: str | Path) -> "RunOptions":
        try:
            text = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise InputError(f"{path}: cannot read run options: {e}") from None
        return cls.parse(text, str(path))

    @classmethod
    def parse(cls, text: str, path: str) -> "RunOptions":
        try:
            raw = json.loads(text, parse_constant=_no_constant)    # NaN, Infinity: not JSON
        except ValueError as e:
            raise InputError(f"{path}: cannot read run options: {e}") from None
        if not isinstance(raw, dict):
            raise InputError(f"{path}: run options must be a JSON object")
        check_against_schema(raw, path)
        known = {f.name for f in fields(cls)}
        for k in raw:
            if k not in known:
                raise InputError(f"{path}: key '{k}': unknown run option")
        types = {"scenario_path": (str, type(None)), "seed": (int, type(None)),
                 "duration_s": (int, float, type(None)), "ber": (int, float, type(None)),
                 "crc": (str, type(None)), "out_dir": (str, type(None)),
                 "vcd": (bool,), "pcap": (bool,), "realtime": (bool,), "host_port": (int, type(None)),
                 "coupling": (str, type(None)),
                 "deadline_s": (int, float), "startup_deadline_s": (int, float)}
        for k, v in raw.items():
            if not isinstance(v, types[k]) or (isinstance(v, bool) and bool not in types[k]):
                raise InputError(f"{path}: key '{k}': wrong type {type(v).__name__}")
        return cls(**raw)

    @property
    def seed_or(self) -> int:
        return self.seed if self.seed is not None else self.scenario().seed
