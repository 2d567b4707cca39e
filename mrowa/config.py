"""Strict reading of TOML tables: unknown keys, wrong types and bad values are errors
that name the file, the key and the problem (exit code 2 at the CLI)."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Callable

from mrowa.errors import InputError


# Limits on what a TOML file may be, checked before it is parsed: tomllib has no limit on
# nesting (a few hundred levels of `[[[...` exhaust the interpreter's stack), and a file
# the size of a disk image is a wrong path, not a scenario.
MAX_TOML_BYTES = 16 * 1024 * 1024
MAX_TOML_DEPTH = 32
# The longest simulated time anything may be given, in seconds: a day. Durations, command
# times and fault windows are checked against it where they are parsed, so no process
# is handed a time it cannot count in integer nanoseconds of a 64-bit clock.
MAX_SIM_S = 86_400.0


def read_text(path: str | Path, what: str = "", max_bytes: int = MAX_TOML_BYTES) -> str:
    """A text file's contents as UTF-8; any failure is an InputError naming the file."""
    p = Path(path)
    label = f"{p}{what}"
    try:
        with p.open("rb") as f:
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise InputError(f"{label}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{label}: is a folder, not a file") from None
    except OSError as e:
        raise InputError(f"{label}: cannot read: {e.strerror or e}") from None
    if len(data) > max_bytes:
        raise InputError(f"{label}: larger than {max_bytes // (1024 * 1024)} MiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise InputError(f"{label}: not UTF-8 text: byte {data[e.start]:#04x} at line {line} "
                         f"(offset {e.start})") from None


def toml_nesting(text: str) -> int:
    """The deepest nesting of arrays and inline tables in TOML text (table headers
    count one or two), found without parsing: strings and comments are skipped."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(0, depth - 1)
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c in "\"'":
            q3 = c * 3
            if text.startswith(q3, i):
                end, i = q3, i + 3
            else:
                end, i = c, i + 1
            while i < n and not text.startswith(end, i):
                if c == '"' and text[i] == "\\":
                    i += 1
                elif len(end) == 1 and text[i] == "\n":
                    break                   # an unclosed one-line string: tomllib says so
                i += 1
            i += len(end)
            # a closing run of up to five quotes: the extra ones belong to the string
            while len(end) == 3 and i < n and text[i] == c:
                i += 1
            continue
        i += 1
    return deepest


def _depth_of(value: Any) -> int:
    """How deep tables and arrays nest below a parsed file's top table (dotted keys
    nest too): `a = [[1]]` is 2 deep, like toml_nesting counts it."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            deepest = max(deepest, d)
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, list):
            deepest = max(deepest, d)
            stack.extend((x, d + 1) for x in v)
    return deepest


def parse_toml(text: str, label: str) -> dict[str, Any]:
    """TOML text to a table, nesting bounded; errors are InputErrors naming `label`."""
    # counting the brackets bounds the depth from above: most files need no scan
    if text.count("[") + text.count("{") > MAX_TOML_DEPTH and toml_nesting(text) > MAX_TOML_DEPTH:
        raise InputError(f"{label}: arrays or tables nested more than {MAX_TOML_DEPTH} deep")
    try:
        raw = tomllib.loads(text)
    except ValueError as e:             # TOMLDecodeError, or an integer of over 4300 digits
        raise InputError(f"{label}: not valid TOML: {e}") from None
    except RecursionError:             # the scan above should have caught it; never a traceback
        raise InputError(f"{label}: arrays or tables nested too deep") from None
    if _depth_of(raw) > MAX_TOML_DEPTH:
        raise InputError(f"{label}: tables nested more than {MAX_TOML_DEPTH} deep")
    return raw


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file: UTF-8, at most MAX_TOML_BYTES, nested at most MAX_TOML_DEPTH;
    a missing or unreadable file or a syntax error is an InputError naming it."""
    return parse_toml(read_text(path), str(path))


class Where:
    """A location in a config: file name plus dotted key path, for error messages."""

    def __init__(self, source: str, key: str = ""):
        self.source = source
        self.key = key

    def __truediv__(self, child: str | int) -> "Where":
        k = f"{self.key}.{child}" if self.key else str(child)
        return Where(self.source, k)

    def error(self, problem: str) -> InputError:
        if self.key:
            return InputError(f"{self.source}: key '{self.key}': {problem}")
        return InputError(f"{self.source}: {problem}")


def reject_unknown(table: dict[str, Any], allowed: set[str] | dict[str, Any], where: Where) -> None:
    if not isinstance(table, dict):
        raise where.error(f"expected a table, got {type(table).__name__}")
    for k in table:
        if k not in allowed:
            known = ", ".join(sorted(allowed))
            raise (where / k).error(f"unknown key (known: {known})")


def as_float(v: Any, where: Where, *, lo: float | None = None, hi: float | None = None,
             positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise where.error(f"expected a number, got {type(v).__name__} {v!r}")
    try:
        f = float(v)
    except OverflowError:               # a TOML integer of hundreds of digits
        raise where.error(f"expected a finite number, got an integer of {v.bit_length()} bits") from None
    if not math.isfinite(f):
        raise where.error(f"expected a finite number, got {v!r}")
    if positive and f <= 0:
        raise where.error(f"must be > 0, got {v!r}")
    if lo is not None and f < lo:
        raise where.error(f"must be >= {lo}, got {v!r}")
    if hi is not None and f > hi:
        raise where.error(f"must be <= {hi}, got {v!r}")
    return f


def as_time_s(v: Any, where: Where, *, positive: bool = False) -> float:
    """A simulated time in seconds: >= 0 (or > 0), at most MAX_SIM_S."""
    return as_float(v, where, lo=None if positive else 0.0, hi=MAX_SIM_S, positive=positive)


def as_int(v: Any, where: Where, *, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise where.error(f"expected an integer, got {type(v).__name__} {v!r}")
    if lo is not None and v < lo:
        raise where.error(f"must be >= {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise where.error(f"must be <= {hi}, got {v!r}")
    return v


def as_bool(v: Any, where: Where) -> bool:
    if not isinstance(v, bool):
        raise where.error(f"expected true or false, got {type(v).__name__} {v!r}")
    return v


def as_str(v: Any, where: Where, choices: set[str] | None = None) -> str:
    if not isinstance(v, str):
        raise where.error(f"expected a string, got {type(v).__name__} {v!r}")
    if choices is not None and v not in choices:
        raise where.error(f"must be one of {', '.join(sorted(choices))}; got {v!r}")
    return v


def as_floats(v: Any, n: int, where: Where) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        raise where.error(f"expected a list of {n} numbers, got {v!r}")
    return tuple(as_float(x, where / i) for i, x in enumerate(v))


def as_range(v: Any, where: Where) -> tuple[float, float]:
    lo, hi = as_floats(v, 2, where)
    if not lo < hi:
        raise where.error(f"range must be [low, high] with low < high, got {v!r}")
    return lo, hi


def table(v: Any, where: Where) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise where.error(f"expected a table, got {type(v).__name__}")
    return v


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """A copy of base with over's values laid on top, tables merged key by key."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = v
    return out


Validator = Callable[[Any, Where], Any]


def timed_choice(t: dict[str, Any], where: Where, kinds: tuple[str, ...],
                 extra: set[str] = frozenset()) -> tuple[int, str]:
    """The head of a timed command table (scenario [[commands]], a host session's):
    `at_s` and exactly one of `kinds`; returns (at_ns, kind). `direction_deg` is only
    for walk_mm."""
    reject_unknown(t, {"at_s", "direction_deg", *kinds, *extra}, where)
    at_ns = int(round(as_time_s(t.get("at_s", 0.0), where / "at_s") * 1e9))
    given = [k for k in kinds if k in t]
    if len(given) != 1:
        raise where.error(f"give exactly one of {', '.join(kinds)}; got {given or 'none'}")
    if "direction_deg" in t and given[0] != "walk_mm":
        raise (where / "direction_deg").error("only a walk_mm command takes a direction")
    return at_ns, given[0]
