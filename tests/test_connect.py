"""Flight card: connect. A pymavlink ground station finds the vehicle and reads its identity.

What PX4 SITL gives a client (mavlink_compat.md §1-§3, §9.4), and so must Air-Ball:
- unsolicited HEARTBEATs on both links (clients only listen), from sysid 1+instance / compid 1,
  MAV_TYPE_HEXAROTOR, MAV_AUTOPILOT_PX4, CUSTOM_MODE_ENABLED, MAVLink 2 framing, at 1 Hz
  (vehicle time);
- AUTOPILOT_VERSION on REQUEST_MESSAGE(148) and on REQUEST_AUTOPILOT_CAPABILITIES, sent
  before the COMMAND_ACK(ACCEPTED), with the MAVLink 2 / MISSION_INT / COMMAND_INT /
  SET_POSITION_TARGET_LOCAL_NED / bytewise-parameter capability bits the clients look at.
"""
from pymavlink import mavutil

from harness.vehicle import Vehicle

M = mavutil.mavlink

REQUIRED_CAPS = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    M.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
    M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
    M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
)


def _autopilot_heartbeats(v, n, timeout=15.0):
    out = []
    while len(out) < n:
        m = v.recv("HEARTBEAT", timeout=timeout)
        assert m is not None, f"only {len(out)} HEARTBEATs"
        if m.get_srcComponent() == 1:
            out.append(m)
    return out


def test_heartbeat_identity_and_rate(stack, vehicle):
    """API link: the identity every client keys on, and 1 Hz in vehicle time while idle."""
    sysid = 1 + stack.ports.instance
    hbs = _autopilot_heartbeats(vehicle, 1)
    hb = hbs[0]
    assert hb.get_srcSystem() == sysid
    assert hb.type == M.MAV_TYPE_HEXAROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "a fresh vehicle reports ARMED"
    assert hb.mavlink_version == 3
    # MAVLink 2 framing (PX4 SITL forces MAV_PROTO_VER 2 so QGC never drops early packets).
    assert hb.get_msgbuf()[0] == 0xFD, "not a MAVLink 2 frame"

    # Rate: autopilot heartbeats over 10 s of vehicle time. PX4 adds one at once on every
    # arming/mode/status change (the boot status settles in the first seconds), so count only
    # the periodic ones, those that repeat the previous state: 10 ± 1 for the window's ends,
    # and no gap over one period (+0.1 s for the telemetry clock's resolution).
    vehicle.wait_sim(1.0)
    t0 = vehicle.sim_time_s()
    beats = []                      # (vehicle time, state)
    while vehicle.sim_time_s() - t0 < 10.0:
        m = vehicle.recv(timeout=5.0)
        assert m is not None, "telemetry stopped"
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
            beats.append((vehicle.sim_time_s(), (m.base_mode, m.custom_mode, m.system_status)))
    periodic = [t for (t, st), (_, prev) in zip(beats[1:], beats) if st == prev]
    assert 9 <= len(periodic) + 1 <= 11, f"{len(beats)} HEARTBEATs in 10 s: {beats}"
    gaps = [b[0] - a[0] for a, b in zip(beats, beats[1:])]
    assert max(gaps) <= 1.1, f"HEARTBEAT gap {max(gaps):.2f} s"
    assert stack.autopilot.alive()


def test_gcs_link_heartbeat(stack):
    """GCS link (18570+i → --gcs-remote): unsolicited heartbeats there too, same identity."""
    gcs = Vehicle(stack.ports.gcs_remote)
    try:
        hb = gcs.wait_heartbeat(timeout=20)
        while hb.get_srcComponent() != 1:
            hb = gcs.recv("HEARTBEAT", timeout=5)
        assert hb.get_srcSystem() == 1 + stack.ports.instance
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_HEXAROTOR
        # The GCS link answers commands itself (replies go to the GCS peer, not the API link).
        gcs.mav.command_long_send(gcs.conn.target_system, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                  M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        m = gcs.recv("AUTOPILOT_VERSION", timeout=5)
        assert m is not None, "no AUTOPILOT_VERSION on the GCS link"
    finally:
        gcs.close()


def test_autopilot_version(stack, vehicle):
    """REQUEST_MESSAGE(AUTOPILOT_VERSION): the message first, then ACK ACCEPTED (PX4 order)."""
    vehicle.pump()
    vehicle.mav.command_long_send(vehicle.conn.target_system, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                  M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    order = []
    version = ack = None
    while ack is None:
        m = vehicle.recv(["AUTOPILOT_VERSION", "COMMAND_ACK"], timeout=5)
        assert m is not None, f"no answer to REQUEST_MESSAGE (got {order})"
        if m.get_type() == "COMMAND_ACK":
            if m.command != M.MAV_CMD_REQUEST_MESSAGE:
                continue
            ack = m
        else:
            version = m
        order.append(m.get_type())
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert version is not None and order.index("AUTOPILOT_VERSION") < order.index("COMMAND_ACK")
    assert version.get_srcSystem() == 1 + stack.ports.instance
    assert version.get_srcComponent() == 1
    # The ACK is addressed to us (MAVSDK drops ACKs addressed to someone else).
    assert (ack.target_system, ack.target_component) in ((0, 0), (255, 190))
    for cap in REQUIRED_CAPS:
        assert version.capabilities & cap, f"capability bit {cap} missing"
    # uid differs per instance so that ground stations tell instances apart.
    assert version.uid & 0xFF == 1 + stack.ports.instance
    assert version.flight_sw_version != 0

    # The legacy request MAVSDK falls back to: REQUEST_AUTOPILOT_CAPABILITIES (520).
    vehicle.pump()
    vehicle.mav.command_long_send(vehicle.conn.target_system, 1,
                                  M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0,
                                  1, 0, 0, 0, 0, 0, 0)
    m = vehicle.recv("AUTOPILOT_VERSION", timeout=5)
    assert m is not None and m.capabilities == version.capabilities
