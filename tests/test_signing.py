"""Flight cards: link security. MAVLink 2 signing with pymavlink as the ground station
(`setup_signing`, its own signature check as the interop reference), MAV_SIGN_CFG, persistence
of the key and timestamp, SYSID_ENFORCE / SYSID_MYGCS, and loopback-only binding.

The vehicle's trusted setup link is the API link (the binary's default while bound to
loopback: the companion computer's wire on a real vehicle, PX4's USB); the GCS link stands for
the radio, where signing is required once a key is set (MAV_SIGN_CFG 1, the default).
A refused frame gets no answer (no COMMAND_ACK): a refusal shows as a missing ACK, an unchanged
vehicle state, and the link's counters in the loop-health NAMED_VALUE_INTs (`SG_UNSIGN`,
`SG_BADSIG`, `SG_REPLAY`, `ID_REFUSE`, …) plus one rate-limited STATUSTEXT per reason.

Timing: "no ACK" is judged after 1.5 s of wall time, 7.5 s of vehicle time at the stack's speed
factor 5: the autopilot answers a command in one poll (4 ms), MAVSDK gives up after 0.5 s.
"""
import os
import stat
import time

from pymavlink import mavutil

from harness import gcs
from harness import signing as sg
from harness.vehicle import Vehicle

M = mavutil.mavlink
INT32 = M.MAV_PARAM_TYPE_INT32
NO_ACK_S = 1.5
KEY = sg.key_from_passphrase("air-ball h2 signing card")


def _gcs_client(stack, sysid=255):
    """A pymavlink ground station on the GCS link (the vehicle sends it to 14450+i)."""
    g = Vehicle(stack.ports.gcs_remote, source_system=sysid)
    g.wait_heartbeat(timeout=20)
    return g


def _probe(v, timeout=NO_ACK_S, health=None):
    """REQUEST_MESSAGE(AUTOPILOT_VERSION): a harmless command; its ACK or None."""
    _drain(v, health)
    v.mav.command_long_send(v.conn.target_system, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    return sg.wait_ack(v, M.MAV_CMD_REQUEST_MESSAGE, timeout, health)


def _drain(v, health=None):
    """Empty the client's socket before a request: at speed factor 5 the vehicle sends ~2,000
    messages/s per link, and a client that stopped reading for a second has a full socket
    buffer, in which the kernel drops the answer."""
    while True:
        m = v.conn.recv_match(blocking=False)
        if m is None:
            return
        v._note(m)
        if health is not None:
            health.note(m)


def _arm(v, arm=True):
    _drain(v)
    return v.arm() if arm else v.disarm()


def _signed_heartbeat(v, timeout=10.0):
    """The next vehicle HEARTBEAT that arrives signed (frames in flight at setup may not be)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv("HEARTBEAT", timeout=1.0)
        if m is not None and m.get_srcComponent() == 1 and sg.is_signed_frame(m):
            return m
    return None


def _enable(stack, vehicle):
    """SETUP_SIGNING on the trusted (API) link, then sign that link; returns a signed HB."""
    sg.send_setup_signing(vehicle, KEY)
    sg.sign_with(vehicle, KEY)
    hb = _signed_heartbeat(vehicle)
    assert hb is not None, "no signed HEARTBEAT after SETUP_SIGNING"
    return hb


def _armed_now(v):
    """Arm state from a HEARTBEAT at least a second (vehicle time) newer than now."""
    v.wait_sim(1.2)
    return v.armed()


def _no_auto_disarm(vehicle):
    # COM_DISARM_PRFLT: an armed vehicle that does not take off disarms after 10 s (2 s wall at
    # speed 5); at its 20 s maximum each armed phase below ends before it. (Its documented
    # "negative disables" is not honoured: params_map clamps -1 to 0, an immediate disarm.)
    assert gcs.set_param(vehicle, "COM_DISARM_PRFLT", 20.0, M.MAV_PARAM_TYPE_REAL32) is not None


def test_links_bind_loopback_only(stack, vehicle):
    """Both MAVLink links are bound to 127.0.0.1 (nothing off the machine reaches them)."""
    socks = sg.udp_sockets([stack.ports.gcs_local, stack.ports.api_local])
    for port, entries in socks.items():
        assert entries, f"nothing bound on UDP {port}"
        assert all(ip == "127.0.0.1" for ip, _ in entries), f"UDP {port}: {entries}"
    assert "udp://127.0.0.1:" in stack.autopilot.log_text()


def test_signing_setup_signed_traffic_and_refusals(stack, vehicle):
    """SETUP_SIGNING only from the trusted link; then every vehicle frame is signed and
    verifies in pymavlink; signed commands are obeyed; unsigned, badly signed and replayed
    ones are dropped unanswered, the vehicle unchanged, each counted."""
    sysid = 1 + stack.ports.instance
    _no_auto_disarm(vehicle)
    g = _gcs_client(stack)
    health = sg.Health(g)
    try:
        # Not from the radio link.
        sg.send_setup_signing(g, KEY)
        assert health.wait("SG_SETUP", lambda n: n >= 1) == 1
        assert any("not the trusted setup link" in t for t in health.texts)
        hb = g.recv("HEARTBEAT", timeout=5)
        assert hb is not None and not sg.is_signed_frame(hb), "signing must still be off"

        _enable(stack, vehicle)
        good_before = vehicle.conn.mav.signing.goodsig_count
        vehicle.wait_sim(2.0)
        sig = vehicle.conn.mav.signing
        assert sig.goodsig_count > good_before and sig.badsig_count == 0, \
            f"pymavlink: {sig.goodsig_count} good, {sig.badsig_count} bad signatures"
        # The radio-link client has no key yet: it sees signed frames it cannot check.
        assert _signed_heartbeat(g) is not None

        # Unsigned command on the radio link: no ACK, not armed, counted.
        assert _probe(g, health=health) is None, \
            "unsigned command answered while signing is required"
        assert not _armed_now(vehicle)
        assert health.wait("SG_UNSIGN", lambda n: n >= 1) is not None
        assert any("unsigned message refused" in t for t in health.texts)

        # Signed: obeyed.
        sg.sign_with(g, KEY)
        assert _probe(g, timeout=3, health=health) is not None, "signed command not answered"
        assert _arm(g) == M.MAV_RESULT_ACCEPTED
        assert vehicle.wait_armed(True, timeout=10)

        # Replay: a signed disarm is obeyed once; the same bytes again are refused.
        disarm = g.mav.command_long_encode(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                           0, 0, 0, 0, 0, 0, 0).pack(g.mav)
        _drain(g)
        g.conn.write(disarm)
        assert sg.wait_ack(g, M.MAV_CMD_COMPONENT_ARM_DISARM, 3).result == M.MAV_RESULT_ACCEPTED
        assert vehicle.wait_armed(False, timeout=10)
        vehicle.wait_sim(1.5)  # past the retry window: the next arm is a new command
        assert _arm(g) == M.MAV_RESULT_ACCEPTED
        assert vehicle.wait_armed(True, timeout=10)
        vehicle.wait_sim(1.5)
        _drain(g, health)
        g.conn.write(disarm)
        assert sg.wait_ack(g, M.MAV_CMD_COMPONENT_ARM_DISARM, NO_ACK_S, health) is None, \
            "replayed disarm answered"
        assert _armed_now(vehicle), "replayed disarm obeyed"
        assert health.wait("SG_REPLAY", lambda n: n >= 1) is not None

        assert _arm(g, False) == M.MAV_RESULT_ACCEPTED
        assert vehicle.wait_armed(False, timeout=10)

        # Wrong key: refused. (This client cannot read the signed answers meanwhile.)
        sg.sign_with(g, sg.key_from_passphrase("not the key"))
        g.mav.command_long_send(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert not _armed_now(vehicle), "badly signed arm obeyed"
        sg.sign_with(g, KEY)
        assert health.wait("SG_BADSIG", lambda n: n >= 1) is not None
        print(f"\nsigning counters (GCS link): {health.values}")
    finally:
        g.close()


def test_sign_cfg_policies_and_zero_key_disables(stack, vehicle):
    """MAV_SIGN_CFG 0 accepts unsigned and signed frames, 2 refuses unsigned ones even on the
    trusted link, 1 takes them there; an all-zero key turns signing off."""
    _enable(stack, vehicle)
    g = _gcs_client(stack)
    try:
        assert _probe(g) is None, "MAV_SIGN_CFG 1: unsigned refused on the radio link"
        assert _probe(vehicle, timeout=3) is not None, "signed, trusted link"
        sg.stop_signing(vehicle)
        assert _probe(vehicle, timeout=3) is not None, "MAV_SIGN_CFG 1: unsigned OK when trusted"
        sg.sign_with(vehicle, KEY)

        assert gcs.set_param(vehicle, "MAV_SIGN_CFG", 0, INT32) is not None
        assert _probe(g, timeout=3) is not None, "MAV_SIGN_CFG 0: unsigned accepted"
        sg.sign_with(g, KEY)
        assert _probe(g, timeout=3) is not None, "MAV_SIGN_CFG 0: signed accepted"
        sg.stop_signing(g)

        assert gcs.set_param(vehicle, "MAV_SIGN_CFG", 2, INT32) is not None
        sg.stop_signing(vehicle)
        assert _probe(vehicle) is None, "MAV_SIGN_CFG 2: unsigned refused on the trusted link"
        sg.sign_with(vehicle, KEY)
        assert _probe(vehicle, timeout=3) is not None

        # All-zero key (signed, as MAV_SIGN_CFG 2 requires): signing off everywhere.
        sg.send_setup_signing(vehicle, bytes(32), 0)
        sg.stop_signing(vehicle)
        deadline = time.monotonic() + 10
        hb = None
        while time.monotonic() < deadline:
            hb = g.recv("HEARTBEAT", timeout=1.0)
            if hb is not None and hb.get_srcComponent() == 1 and not sg.is_signed_frame(hb):
                break
            hb = None
        assert hb is not None, "vehicle still signing after an all-zero key"
        assert _probe(g, timeout=3) is not None, "unsigned refused after signing was disabled"
    finally:
        g.close()


def test_key_and_timestamp_survive_restart(stack, vehicle):
    """The key and timestamp are saved (mode 0600, never logged) and loaded at start; the
    vehicle's timestamp after the restart is beyond the last one it sent before."""
    hb = _enable(stack, vehicle)
    vehicle.wait_sim(2.0)
    last = hb
    vehicle.pump()
    for _ in range(20):
        m = vehicle.recv("HEARTBEAT", timeout=1.0)
        if m is not None and sg.is_signed_frame(m):
            last = m
            break
    ts_before = sg.trailer(last)[1]
    stack.autopilot.stop()
    path = stack.params_file.with_name(stack.params_file.name + ".signing")
    data = path.read_bytes()
    assert len(data) == 40 and data[:32] == KEY
    stored_ts = int.from_bytes(data[32:], "little")
    assert stored_ts > ts_before, "shutdown saved a timestamp behind the frames sent"
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    log = stack.autopilot.log_text()
    assert KEY.hex() not in log and KEY.hex().upper() not in log and "signing on" not in log

    stack.start_autopilot()
    # pymavlink (still holding the vehicle's stream) refuses a timestamp that went back, so a
    # verified HEARTBEAT already proves the clock moved on; check it explicitly too.
    bad_before = vehicle.conn.mav.signing.badsig_count
    hb2 = _signed_heartbeat(vehicle, timeout=30)
    assert hb2 is not None, "no signed HEARTBEAT after the restart"
    assert vehicle.conn.mav.signing.badsig_count == bad_before
    ts_after = sg.trailer(hb2)[1]
    assert ts_after > stored_ts >= ts_before, (ts_before, stored_ts, ts_after)
    log = stack.autopilot.log_text()
    assert "signing on" in log and KEY.hex() not in log
    g = _gcs_client(stack)
    try:
        assert _probe(g) is None, "the restarted vehicle accepts unsigned radio commands"
    finally:
        g.close()


def test_sysid_enforce_and_mygcs(stack, vehicle):
    """SYSID_ENFORCE 1: a foreign system's commands are dropped (reads still answered), the
    SYSID_MYGCS system commands; changing SYSID_MYGCS takes effect at once, on both links."""
    _no_auto_disarm(vehicle)
    foreign = _gcs_client(stack, sysid=42)
    health = sg.Health(foreign)
    try:
        assert gcs.set_param(vehicle, "SYSID_ENFORCE", 1, INT32) is not None
        _drain(foreign, health)
        foreign.mav.command_long_send(foreign.conn.target_system, 1,
                                      M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert sg.wait_ack(foreign, M.MAV_CMD_COMPONENT_ARM_DISARM, NO_ACK_S, health) is None
        assert not _armed_now(vehicle)
        assert gcs.read_param(foreign, "SYSID_MYGCS") is not None, "reads must still work"
        assert _probe(foreign, timeout=3) is not None, "REQUEST_MESSAGE is a read"
        assert health.wait("ID_REFUSE", lambda n: n >= 1) is not None
        assert any("SYSID_ENFORCE" in t for t in health.texts)

        assert gcs.set_param(vehicle, "SYSID_MYGCS", 42, INT32) is not None
        assert _arm(foreign) == M.MAV_RESULT_ACCEPTED
        assert vehicle.wait_armed(True, timeout=10)
        _drain(vehicle)
        vehicle.mav.command_long_send(vehicle.conn.target_system, 1,
                                      M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
        assert sg.wait_ack(vehicle, M.MAV_CMD_COMPONENT_ARM_DISARM, NO_ACK_S) is None, \
            "255 is no longer SYSID_MYGCS: refused on the API link too"
        assert _armed_now(vehicle)
        assert _arm(foreign, False) == M.MAV_RESULT_ACCEPTED
        assert gcs.set_param(foreign, "SYSID_ENFORCE", 0, INT32) is not None
        assert _probe(vehicle, timeout=3) is not None
    finally:
        foreign.close()


def test_setup_link_flag(stack_factory):
    """`--signing-setup-link none` leaves no link that may provision a key; a bad value is a
    start-up error, not a silent default."""
    from harness import processes
    import subprocess
    exe = processes.bin_dir() / "airball-autopilot"
    bad = subprocess.run([str(exe), "--signing-setup-link", "usb"], capture_output=True,
                         text=True, timeout=20)
    assert bad.returncode == 2 and "expected gcs, api, any or none" in bad.stderr

    stack = stack_factory(speed_factor="5", ap_args=["--signing-setup-link", "none"]).start()
    v = Vehicle(stack.ports.api_remote)
    try:
        v.wait_heartbeat(timeout=30)
        health = sg.Health(v)
        sg.send_setup_signing(v, KEY)
        assert health.wait("SG_SETUP", lambda n: n >= 1) == 1
        hb = _signed_heartbeat(v, timeout=3)
        assert hb is None, "signing was set up although no link is trusted"
        assert _probe(v, timeout=3) is not None
    finally:
        v.close()
