"""The autopilot's parameter file (autopilot/src/params/persist.rs), read as a test sees it.

The file is TOML with one `[params]` table holding the values that differ from their defaults;
integers are TOML integers, floats TOML floats (the float32 value's shortest decimal form).
"""
import struct
import tomllib
from pathlib import Path


def f32(x: float) -> float:
    """`x` rounded to float32."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


class ParamFileError(Exception):
    """The file is not what the autopilot writes."""


def read(path: Path):
    """{name: value} of the file, {} if it does not exist or is empty (blanks and comments
    only); raises ParamFileError when it does not parse or lacks the [params] table (what the
    autopilot would call corrupt)."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return {}
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ParamFileError(f"{path} does not parse ({e}); {len(raw)} bytes: {raw[-200:]!r}")
    if not doc:
        return {}
    table = doc.get("params")
    if not isinstance(table, dict):
        raise ParamFileError(f"{path} has no [params] table: {raw[:200]!r}")
    return table


def effective(file_values: dict, defaults: dict) -> dict:
    """Every parameter's value as the autopilot would load it: the file's, else the default."""
    out = dict(defaults)
    out.update(file_values)
    return out


def same_value(a, b) -> bool:
    """Equal as the autopilot stores them (float32 for floats, exact for ints)."""
    if isinstance(a, float) or isinstance(b, float):
        return f32(float(a)) == f32(float(b))
    return a == b
