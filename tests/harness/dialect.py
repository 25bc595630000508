"""Generate the pymavlink module for the Air-Ball dialect from mavlink-ext's XML at test time.

Nothing generated is checked in: the module is built into a temporary directory from
`mavlink-ext/message_definitions/airball.xml` (which includes the vendored common.xml) and
registered as `pymavlink.dialects.v20.airball`, so `mavutil.mavlink_connection(...,
dialect="airball")` finds it.
"""
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
XML = REPO / "mavlink-ext" / "message_definitions" / "airball.xml"

_module = None


def load():
    """Return the generated dialect module (generated once per process)."""
    global _module
    if _module is not None:
        return _module
    os.environ["MAVLINK20"] = "1"
    from pymavlink.generator import mavgen
    from pymavlink.generator import mavparse

    out_dir = Path(tempfile.mkdtemp(prefix="airball-dialect-"))
    out = out_dir / "airball.py"
    opts = mavgen.Opts(
        output=str(out),
        wire_protocol=mavparse.PROTOCOL_2_0,
        language="Python3",
        validate=False,
    )
    if not mavgen.mavgen(opts, [str(XML)]):
        raise RuntimeError(f"mavgen failed on {XML}")
    spec = importlib.util.spec_from_file_location("pymavlink.dialects.v20.airball", out)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["pymavlink.dialects.v20.airball"] = mod
    spec.loader.exec_module(mod)
    import pymavlink.dialects.v20 as v20

    setattr(v20, "airball", mod)
    _module = mod
    return mod
