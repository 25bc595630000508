"""The Air-Ball dialect coexists with stock tools (DESIGN §2, "Dialect ids").

Every message id and MAV_CMD that `airball.xml` adds is one that no dialect of the installed
pymavlink's `all.xml` uses, so a tool reading our streams with its default dialect (MAVProxy,
mavlogdump and pymavlink default to ardupilotmega, which includes csAirLink) skips our messages
as unknown ids instead of mis-decoding them as BAD_DATA.
"""
import struct
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import all as all_dialects

from harness import dialect
from harness.vehicle import Vehicle


def _ours():
    """(message ids, MAV_CMD values) that airball.xml itself defines (not its includes)."""
    root = ET.parse(dialect.XML).getroot()
    msgs = {int(m.get("id")): m.get("name") for m in root.iter("message")}
    cmds = {}
    for enum in root.iter("enum"):
        if enum.get("name") == "MAV_CMD":
            cmds.update({int(e.get("value")): e.get("name") for e in enum.iter("entry")})
    return msgs, cmds


def test_dialect_ids_are_unused_by_every_pymavlink_dialect():
    msgs, cmds = _ours()
    assert msgs and cmds, "airball.xml defines messages and commands"
    taken_msgs = {i: c.name for i, c in all_dialects.mavlink_map.items()}
    taken_cmds = {v: k for k, v in vars(all_dialects).items()
                  if k.startswith("MAV_CMD_") and isinstance(v, int)}
    clash_msgs = {i: (n, taken_msgs[i]) for i, n in msgs.items() if i in taken_msgs}
    clash_cmds = {v: (n, taken_cmds[v]) for v, n in cmds.items() if v in taken_cmds}
    assert not clash_msgs, f"message ids used by pymavlink's all.xml: {clash_msgs}"
    assert not clash_cmds, f"MAV_CMD values used by pymavlink's all.xml: {clash_cmds}"


def test_stock_dialect_reads_our_telemetry_without_bad_data(stack_factory, test_dir):
    """A tlog of the API link with the Air-Ball status streams on, read by mavlogdump.py with
    its default dialect: no BAD_DATA. The same tlog read with our dialect holds the streams,
    so the check is not vacuous."""
    stack = stack_factory(speed_factor="5").start()
    mod = dialect.load()
    v = Vehicle(stack.ports.api_remote)
    tlog = test_dir / "api.tlog"
    try:
        v.wait_heartbeat(timeout=30)
        for msg_id in (mod.MAVLINK_MSG_ID_AIRBALL_ACTUATOR_STATUS,
                       mod.MAVLINK_MSG_ID_AIRBALL_CONTROLLER_STATUS):
            v.mav.command_long_send(1 + stack.ports.instance, 1,
                                    mod.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                    msg_id, 20_000, 0, 0, 0, 0, 0)
        # Every frame as received (pymavlink keeps the wire bytes), in the tlog format: a
        # big-endian µs timestamp before each frame. Until both streams have been seen a few
        # dozen times; the wall clock only guards against a hang.
        seen = {"AIRBALL_ACTUATOR_STATUS": 0, "AIRBALL_CONTROLLER_STATUS": 0}
        guard = time.monotonic() + 120
        with open(tlog, "wb") as f:
            while min(seen.values()) < 50 and time.monotonic() < guard:
                m = v.conn.recv_match(blocking=True, timeout=1.0)
                if m is None:
                    continue
                f.write(struct.pack(">Q", int(time.time() * 1e6)) + m.get_msgbuf())
                if m.get_type() in seen:
                    seen[m.get_type()] += 1
        assert min(seen.values()) >= 50, f"status streams not received: {seen}"
    finally:
        v.close()

    ours = mavutil.mavlink_connection(str(tlog), dialect="airball")
    counts = {}
    while (m := ours.recv_match()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts.get("AIRBALL_ACTUATOR_STATUS", 0) >= 50, counts
    assert counts.get("AIRBALL_CONTROLLER_STATUS", 0) >= 50, counts

    mavlogdump = Path(sys.executable).with_name("mavlogdump.py")
    out = subprocess.run([sys.executable, str(mavlogdump), str(tlog)],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    lines = out.splitlines()
    assert any("ATTITUDE_QUATERNION" in ln for ln in lines), "mavlogdump decoded nothing"
    bad = [ln for ln in lines if "BAD_DATA" in ln]
    assert not bad, f"{len(bad)} BAD_DATA lines from the default dialect, e.g. {bad[:2]}"
