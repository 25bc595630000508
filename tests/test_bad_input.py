"""Flight cards: bad input in flight, through the real UDP ports. Nothing bad is obeyed, every
refusal is answered, and the vehicle keeps flying.

The vehicle takes off and hovers; then the test throws at its ports what a broken radio, a
fuzzer or a buggy script produces, and checks against ground truth that it keeps flying:
HEARTBEATs keep coming at 1 Hz, it stays armed and in its mode, it holds its altitude, and it
still answers valid requests afterwards (DESIGN §8: "bad input never crashes the autopilot").

- Corrupted frames (truncated, bad CRC, bit flips, lying lengths, unknown flags, signed,
  unknown ids, noise) made from *dangerous* originals: a forced disarm or termination, and the
  state-changing protocol messages (PARAM_SET, MISSION_CLEAR_ALL, setpoints, DO_SET_MODE). A
  parser that let one through would drop the vehicle, move it, or change what it stores.
- Setpoints: every SET_POSITION_TARGET_LOCAL_NED type_mask form MAVSDK, MAVProxy and pymavlink
  send, SET_ATTITUDE_TARGET and AIRBALL_POSE_SETPOINT, with NaN, ±inf and out-of-range values
  in each used field, bad frames, flags and quaternions: refused (STATUSTEXT per reason),
  never flown, and no proof of life for OFFBOARD; each valid form is accepted on its own.
- Parameters: out of range, NaN, inf, wrong type, unknown names: one PARAM_VALUE with the
  unchanged value per refusal (one STATUSTEXT each), the file untouched.
- Commands with NaN / out-of-range / unknown values: exactly one refusing COMMAND_ACK each.
- Missions: counts over capacity, unknown types, unflyable frames / commands / parameters,
  out-of-sequence and wrong-type items, a second uploader, a stalled upload: the right
  MISSION_ACK result each, the stored plan unchanged.

Refusals are counted the way a ground station can count them (one ACK / echo / text each):
the autopilot's own counters (link RxStats, OffboardStats, ParamStats, MissionStats) are not
reported on any link, so they cannot be read from here.

Altitude tolerance: the hover is measured before the disturbance (same vehicle, same noise),
and must stay within 0.05 m of that mean: the DESIGN §8 tracking floor. The undisturbed hover
spreads about 2 mm (measured), and anything accepted by mistake is far larger (a disarm or
termination falls 2.5 m within a second; an accepted NaN or 1e9 m setpoint diverges at once;
even 50 ms of a 1e9 m setpoint between two valid ones moves the vehicle centimetres). Attitude:
within 1° (the DESIGN floor) of level, where a flown bad quaternion is a 90° roll.
"""
import math
import struct

import pytest
from pymavlink import mavutil

from harness import badframes, badsetpoints, gcs
from harness.missionio import (HOME_LAT_E7, HOME_LON_E7, is_ack, is_request, send_item,
                               upload_with_bad)
from harness.missionio import plan as mission_plan
from harness.vehicle import quat_angle_deg
from harness.watch import Watch, custom_mode

M = mavutil.mavlink
NAN, INF = float("nan"), float("inf")
ALT_TOL_M = 0.05
#: DESIGN §8 attitude floor: a refused quaternion must leave the attitude within it.
ATT_TOL_DEG = 1.0
#: Window around a protocol timeout, both ends read from telemetry stamps that trail the
#: autopilot's clock by a few ticks (test_link_faults.py): −0.1 / +0.15 s.
EARLY_S, LATE_S = 0.10, 0.15
INT32, REAL32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32


def _custom_mode(name):
    return custom_mode(name)


def _texts(w):
    return [t for _, t in w.texts]


def _hover_reference(v, truth, seconds=2.0):
    alts = gcs.hover_sample(v, truth, seconds)
    return sum(alts) / len(alts), max(alts) - min(alts)


def _assert_kept_flying(w, ref_alt, window, mode):
    t0, t1 = window
    hbs = [h for h in w.heartbeats if t0 <= h[0] <= t1]
    span = t1 - t0
    # 1 Hz in vehicle time: at least span − 1 in any window (the two ends), none missing.
    assert len(hbs) >= math.floor(span) - 1, f"{len(hbs)} HEARTBEATs in {span:.1f} s"
    assert all(armed for _, armed, _ in hbs), "vehicle disarmed during the disturbance"
    assert all(cm == _custom_mode(mode) for _, _, cm in hbs), \
        f"mode changed: {sorted(set(cm for _, _, cm in hbs))}"
    assert w.alt_min >= ref_alt - ALT_TOL_M and w.alt_max <= ref_alt + ALT_TOL_M, \
        f"altitude left {ref_alt:.2f} ± {ALT_TOL_M} m: {w.alt_min:.3f}..{w.alt_max:.3f}"


def _assert_counted(before, after, bad):
    """Every corrupted datagram reached the API link and was counted as refused: the link's
    loop-health report (NAMED_VALUE_INT, autopilot/src/link/egress.rs) counts datagrams
    (RX_DGRAM), framing errors (RX_BAD: bad CRC, malformed, unknown id) and signed frames
    dropped without a key (SG_NOKEY). Each non-empty corrupted datagram holds at least one
    framing error (a garbage run, a bad CRC, a cut frame), so the errors cannot be fewer."""
    d = {k: after.get(k, 0) - before.get(k, 0) for k in set(after) | set(before)}
    n = len(bad)
    n_frames = sum(1 for _, data in bad if data)
    print(f"\nAPI link: {n} corrupted datagrams sent; RX_DGRAM +{d.get('RX_DGRAM', 0)}, "
          f"RX_BAD +{d.get('RX_BAD', 0)}, SG_NOKEY +{d.get('SG_NOKEY', 0)}, "
          f"RX_SHED +{d.get('RX_SHED', 0)}, RX_DEFER +{d.get('RX_DEFER', 0)}")
    assert d.get("RX_DGRAM", 0) >= n_frames, f"only {d.get('RX_DGRAM')} of {n_frames} received"
    refused = d.get("RX_BAD", 0) + d.get("SG_NOKEY", 0) + d.get("RX_SHED", 0)
    assert refused >= n_frames, f"{refused} refusals counted for {n_frames} corrupted datagrams"


def test_garbage_datagrams_while_hovering(stack, vehicle, truth):
    """Truncated, bad-CRC, bit-flipped, lying-length, unknown-flag, signed and random
    datagrams on both links: dropped; the hover goes on; valid commands still work."""
    gcs.takeoff_to_hover(vehicle, truth)
    assert vehicle.wait_mode("HOLD", timeout=10)
    ref_alt, _ = _hover_reference(vehicle, truth)

    sysid = 1 + stack.ports.instance
    v2, v1 = badframes.dangerous_frames(sysid)
    bad = badframes.corruptions(v2, v1)
    sender = badframes.RawSender()
    queue = list(bad)
    ports = (stack.ports.api_local, stack.ports.gcs_local)

    def burst():
        # ~1100 datagrams over ~2 s of vehicle time, to both links.
        for _ in range(30):
            if queue:
                _, data = queue.pop()
                for p in ports:
                    sender.send(data, p)
    w = Watch(vehicle, truth)
    before = w.health_report()
    try:
        window = w.run_for(4.0, each=burst)
        while queue:
            burst()
            w.step()
        after = w.health_report()
        # Valid NaN-laden commands are answered and refused, never obeyed.
        assert vehicle.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, NAN, 21196) == \
            M.MAV_RESULT_DENIED, "ARM_DISARM with NaN param1 not DENIED"
        assert vehicle.command_long(M.MAV_CMD_DO_SET_MODE, NAN, NAN, NAN) == \
            M.MAV_RESULT_DENIED, "DO_SET_MODE with NaN not DENIED"
        window = (window[0], w.run_for(2.0)[1])
    finally:
        sender.close()

    assert stack.autopilot.alive() and stack.sim.alive()
    _assert_kept_flying(w, ref_alt, window, "HOLD")
    _assert_counted(before, after, bad)
    # The parser resynchronised: a valid request right after the flood is answered.
    vehicle.pump()
    vehicle.mav.command_long_send(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                  M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    assert vehicle.recv("AUTOPILOT_VERSION", timeout=5) is not None

    # Control: the intact original of the corrupted frames, sent the same way, is obeyed at
    # once (forced disarm in flight): the raw path reaches the autopilot, and the copies above
    # were dangerous.
    sender = badframes.RawSender()
    try:
        sender.send(v2[0], stack.ports.api_local)
        t_disarm = gcs.wait_heartbeat_state(vehicle, lambda hb: not gcs.armed_flag(hb), 5)
    finally:
        sender.close()
    assert t_disarm is not None, "the intact forced disarm was not obeyed"


def test_corrupted_protocol_frames_change_nothing(stack, vehicle, truth):
    """Corrupted copies (truncated, bad CRC, bit-flipped, lying lengths, unknown flags, signed,
    unknown id) of the messages that change state — a PARAM_SET of MIS_TAKEOFF_ALT and of
    COM_OBL_RC_ACT = 6 (terminate on offboard loss), MISSION_CLEAR_ALL, an empty MISSION_COUNT,
    setpoints 2 m away and a 90° roll, DO_SET_MODE LAND — are the only traffic after a valid
    OFFBOARD stream: none counts as a setpoint (the offboard-loss failsafe comes 1 s after the
    last *valid* one, into HOLD, not a termination), no parameter or mission changes, and the
    intact originals, sent the same way afterwards, are obeyed."""
    v = vehicle
    ts = v.conn.target_system
    plan = mission_plan()
    ack, _ = gcs.upload_mission(v, plan)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    m = gcs.set_param(v, "MPC_XY_CRUISE", 3.75, REAL32)      # the file exists from here on
    assert m is not None
    hover, yaw, ref_alt = _hover_setup(v, truth)
    file_before = stack.params_file.read_bytes()
    v2, v1 = badframes.protocol_frames(ts, hover, yaw)
    bad = badframes.corruptions(v2, v1, seed=7)
    queue = list(bad)
    n_bad = len(queue)
    sender = badframes.RawSender()
    last_good = [0.0]

    def good():
        v.send_position_ned(*hover)
        last_good[0] = gcs.fresh_truth(truth).time_usec * 1e-6

    def burst():
        for _ in range(60):
            if queue:
                sender.send(queue.pop()[1], stack.ports.api_local)

    w = Watch(v, truth)
    max_tilt, track_tilt = _tilt_tracker(truth, badsetpoints.level_q(yaw))
    before = w.health_report()
    try:
        w.run_for(0.5, each=good)
        assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
        w.run_for(1.0, each=good)
        w.heartbeats.clear()
        w.reset_band()
        window = w.run_for(3.0, each=lambda: (burst(), track_tilt()))
        while queue:
            burst()
            w.step()
            track_tilt()
        window = (window[0], w.run_for(0.5)[1])
        after = w.health_report()
    finally:
        sender.close()
    _assert_counted(before, after, bad)
    left = [t for t, _, cm in w.heartbeats if cm != _custom_mode("OFFBOARD")]
    assert left, "still in OFFBOARD on corrupted setpoints only"
    dt = left[0] - last_good[0]
    assert 0.9 <= dt <= 1.15, f"offboard loss {dt:.2f} s after the last valid setpoint"
    _assert_kept_flying(w, ref_alt, (left[0] + 0.1, window[1]), "HOLD")
    assert max_tilt[0] <= ATT_TOL_DEG, f"attitude moved {max_tilt[0]:.2f}°"
    for name, want in (("MIS_TAKEOFF_ALT", 2.5), ("COM_OBL_RC_ACT", 0)):
        m = gcs.read_param(v, name)
        assert m is not None and gcs.decode_param(m.param_value, m.param_type) == \
            pytest.approx(want), f"{name} changed by a corrupted frame"
    assert stack.params_file.read_bytes() == file_before
    got = gcs.download_mission(v)
    assert got is not None and len(got) == len(plan), "mission changed by a corrupted frame"
    print(f"\n{n_bad} corrupted protocol datagrams; offboard loss {dt:.3f} s after the last "
          f"valid setpoint; tilt ≤ {max_tilt[0]:.3f}°")

    # Control: the intact PARAM_SET and MISSION_CLEAR_ALL, sent the same way, are obeyed.
    sender = badframes.RawSender()
    try:
        sender.send(v2[0], stack.ports.api_local)
        m = gcs.wait_param_value(v, "MIS_TAKEOFF_ALT", timeout=5)
        assert m is not None and m.param_value == 40.0, "intact PARAM_SET not obeyed"
        sender.send(v2[2], stack.ports.api_local)
        ack = v.recv("MISSION_ACK", timeout=5)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    finally:
        sender.close()
    assert gcs.download_mission(v) == [], "intact MISSION_CLEAR_ALL not obeyed"
    assert v.land() == M.MAV_RESULT_ACCEPTED


def _hover_setup(v, truth):
    """Take off; the local-frame hover point and heading, and the truth hover reference."""
    gcs.takeoff_to_hover(v, truth)
    lp = v.local_position()
    att = v.recv("ATTITUDE", timeout=5)
    ref_alt, _ = _hover_reference(v, truth)
    return (lp.x, lp.y, lp.z), att.yaw, ref_alt


def _tilt_tracker(truth, q_ref):
    """A callable that records the largest truth attitude departure from `q_ref` [deg]."""
    worst = [0.0]

    def track():
        if truth.odometry is not None:
            worst[0] = max(worst[0], quat_angle_deg(tuple(truth.odometry.q), q_ref))
    return worst, track


def test_nan_setpoints_refused_in_offboard(stack, vehicle, truth):
    """In OFFBOARD with a valid hover stream, every spoiled setpoint (NaN, ±inf and
    out-of-range values in each used field of every client's SET_POSITION_TARGET_LOCAL_NED
    form, bad frames and flags, non-unit / NaN quaternions and bad thrusts and rates in
    SET_ATTITUDE_TARGET, the same in AIRBALL_POSE_SETPOINT) is refused with its STATUSTEXT
    reason and never flown; a stream of *only* spoiled setpoints is no proof of life: the
    offboard-loss failsafe takes over within COM_OF_LOSS_T and the vehicle holds."""
    hover, yaw, ref_alt = _hover_setup(vehicle, truth)
    ts = vehicle.conn.target_system
    mav = vehicle.mav
    matrix = badsetpoints.bad_setpoints(hover, yaw)
    last_good = [0.0]

    def good():
        vehicle.send_position_ned(*hover)
        # Vehicle time now, from the simulator (our telemetry clock may trail by its backlog).
        last_good[0] = gcs.fresh_truth(truth).time_usec * 1e-6

    mask_pos = 3576
    # Valid CRC, payload cut after x (MAVLink 2 trimming): the rest reads as zeros, so
    # type_mask 0 (use everything) and frame 0 (GLOBAL): refused, not a fly-to-origin.
    trimmed = badframes.retrim_v2(bytes(
        mav.set_position_target_local_ned_encode(0, ts, 1, 1, mask_pos, hover[0], hover[1],
                                                 hover[2], 0, 0, 0, 0, 0, 0, 0, 0)
        .pack(mav)), 8)
    k = [0]

    def bad(n=1):
        for _ in range(n):
            i = k[0] % (len(matrix) + 1)
            if i == len(matrix):
                vehicle.conn.write(trimmed)
            else:
                matrix[i].send(mav, ts)
            k[0] += 1

    def good_with_nan_ignored():
        # NaN only in fields the mask says to ignore (velocity, acceleration, yaw, yaw rate):
        # valid, as PX4 reads them (some clients fill unused fields with NaN).
        mav.set_position_target_local_ned_send(0, ts, 1, 1, mask_pos, *hover,
                                               NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        last_good[0] = gcs.fresh_truth(truth).time_usec * 1e-6

    w = Watch(vehicle, truth)
    max_tilt, track_tilt = _tilt_tracker(truth, badsetpoints.level_q(yaw))
    # Prime the stream, then switch (PX4 refuses OFFBOARD without a fresh setpoint).
    w.run_for(0.5, each=good)
    assert vehicle.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    w.run_for(1.0, each=good)
    # Not over-strict: 2.5 s (> COM_OF_LOSS_T) of setpoints with NaN in ignored fields only
    # keep OFFBOARD alive.
    window = w.run_for(2.5, each=good_with_nan_ignored)
    _assert_kept_flying(w, ref_alt, window, "OFFBOARD")

    sent_at = []          # (vehicle time, count so far) of every burst

    def paced(per_s):
        """Send `per_s` bad setpoints per second of vehicle time, whatever the call rate."""
        state = {"t": None}

        def call():
            now = vehicle.sim_time_s()
            if state["t"] is None:
                state["t"], n = now, 1
            else:
                n = int((now - state["t"]) * per_s)
                state["t"] += n / per_s
            bad(n)
            sent_at.append((now, k[0]))
        return call

    # Phase 1: the whole matrix twice over 4 s of vehicle time, beside the valid stream.
    burst = paced(2 * (len(matrix) + 1) / 4.0)

    def mixed():
        good()
        burst()
        track_tilt()
    w.texts.clear()
    window = w.run_for(4.0, each=mixed)
    assert k[0] >= len(matrix) + 1, f"only {k[0]} of {len(matrix) + 1} sent"
    _assert_kept_flying(w, ref_alt, window, "OFFBOARD")
    for reason in sorted({sp.reason for sp in matrix}):
        assert any(badsetpoints.TEXT[reason] in t for t in _texts(w)), \
            f"no '{badsetpoints.TEXT[reason]}' refusal text: {_texts(w)}"
    assert max_tilt[0] <= ATT_TOL_DEG, f"attitude moved {max_tilt[0]:.2f}° on refused setpoints"

    # Phase 2: only bad setpoints, the whole matrix every 0.4 s, so that one accepted entry
    # would keep OFFBOARD alive past COM_OF_LOSS_T. 1 s after the last *valid* one OFFBOARD
    # must end (announced by an immediate HEARTBEAT) into the failsafe hold (COM_OBL_RC_ACT 0
    # = Position → hold without RC), still armed, still at altitude. The send time is the
    # simulator's clock from a truth sample just read, and the heartbeat's is the newest
    # telemetry stamp before it, which trails by a few ticks (measured 0.98-1.00 s): 1.0 s
    # −0.1/+0.15 s.
    w.heartbeats.clear()
    w.alt_min, w.alt_max = INF, -INF
    sent_at.clear()
    w.run_for(3.0, each=paced((len(matrix) + 1) / 0.4))
    left = [t for t, _, cm in w.heartbeats if cm != _custom_mode("OFFBOARD")]
    assert left, "still in OFFBOARD on a stream of refused setpoints"
    dt = left[0] - last_good[0]
    assert 0.9 <= dt <= 1.15, f"offboard loss {dt:.2f} s after the last valid setpoint"
    # Every entry went out after the last valid setpoint and before the failsafe (past the
    # 0.15 s tolerance): each one, had it been taken as valid, would have delayed it.
    in_window = [c for t, c in sent_at if last_good[0] + 0.15 <= t <= left[0] - 0.02]
    assert in_window and in_window[-1] - in_window[0] >= len(matrix) + 1, \
        f"only {in_window[-1] - in_window[0] if in_window else 0} sent inside the window"
    assert all(armed for _, armed, _ in w.heartbeats)
    assert w.alt_min >= ref_alt - ALT_TOL_M and w.alt_max <= ref_alt + ALT_TOL_M, \
        f"altitude left {ref_alt:.2f} ± {ALT_TOL_M} m: {w.alt_min:.3f}..{w.alt_max:.3f}"
    assert stack.autopilot.alive()
    print(f"\n{len(matrix) + 1} spoiled setpoints, {k[0]} sent "
          f"({in_window[-1] - in_window[0]} between the last valid one and the failsafe); "
          f"offboard loss {dt:.3f} s after the last valid one; tilt ≤ {max_tilt[0]:.3f}°")
    assert vehicle.land() == M.MAV_RESULT_ACCEPTED


def test_every_setpoint_form_is_accepted_alone(stack, vehicle, truth):
    """The control for the test above: every form (each client's type_mask, attitude only,
    the Air-Ball pose) is accepted *on its own* — a stream of only that form keeps OFFBOARD
    for 1.3 s > COM_OF_LOSS_T — and holds the hover, so the refusals above are the values',
    not the forms'. Then a valid 10° roll in SET_ATTITUDE_TARGET is flown (the attitude
    channel is live) and a non-unit 90° roll beside it is not."""
    hover, yaw, ref_alt = _hover_setup(vehicle, truth)
    ts, mav = vehicle.conn.target_system, vehicle.mav
    w = Watch(vehicle, truth)
    w.run_for(0.5, each=lambda: vehicle.send_position_ned(*hover))
    assert vehicle.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    w.run_for(1.0, each=lambda: vehicle.send_position_ned(*hover))
    for sp in badsetpoints.valid_forms(hover, yaw):
        w.reset_band()
        w.heartbeats.clear()
        window = w.run_for(1.3, each=lambda sp=sp: sp.send(mav, ts))
        hbs = [cm for t, _, cm in w.heartbeats if t >= window[0]]
        assert hbs and all(cm == _custom_mode("OFFBOARD") for cm in hbs), \
            f"{sp.label}: OFFBOARD lost on its own stream (refused?)"
        assert w.alt_min >= ref_alt - ALT_TOL_M and w.alt_max <= ref_alt + ALT_TOL_M, \
            f"{sp.label}: altitude {w.alt_min:.3f}..{w.alt_max:.3f}, hover {ref_alt:.3f}"

    # Attitude: a unit 10° roll is flown; a 90° roll with |q| = 1.05 next to it is not.
    roll10 = badsetpoints.roll_q(yaw, math.radians(10))
    bad90 = tuple(1.05 * c for c in badsetpoints.roll_q(yaw, math.pi / 2))
    max_tilt, track_tilt = _tilt_tracker(truth, roll10)

    def roll(bad_too):
        vehicle.send_position_ned(*hover)
        mav.set_attitude_target_send(0, ts, 1, 7 | 64, list(roll10), 0, 0, 0, 0, [0, 0, 0])
        if bad_too:
            mav.set_attitude_target_send(0, ts, 1, 7 | 64, list(bad90), 0, 0, 0, 0, [0, 0, 0])
    w.run_for(2.0, each=lambda: roll(False))
    q = tuple(gcs.fresh_truth(truth).q)
    assert quat_angle_deg(q, roll10) <= ATT_TOL_DEG, \
        f"10° roll not flown: {quat_angle_deg(q, roll10):.2f}° away"
    w.run_for(2.0, each=lambda: (roll(True), track_tilt()))
    assert max_tilt[0] <= ATT_TOL_DEG, \
        f"non-unit 90° roll moved the attitude {max_tilt[0]:.2f}° from the valid 10° roll"
    w.run_for(1.5, each=lambda: vehicle.send_position_ned(*hover))
    assert vehicle.land() == M.MAV_RESULT_ACCEPTED


def _bits_as_float(bits: int) -> float:
    """The float whose IEEE-754 bits are `bits` (how a bytewise integer travels)."""
    return struct.unpack("<f", struct.pack("<I", bits & 0xFFFFFFFF))[0]


def _raw_param_set(v, name: bytes, slot: float, wire: int, target=None):
    v.mav.param_set_send(v.conn.target_system if target is None else target, 1, name, slot,
                         wire)


def test_bad_parameter_sets_refused_with_the_old_value(stack, vehicle, truth):
    """Out-of-range, NaN, infinite and wrongly typed PARAM_SETs for a float and an int
    parameter, in flight: each is refused with exactly one PARAM_VALUE carrying the unchanged
    value and type (the spec's acknowledgement, what QGC and MAVProxy wait for) and exactly one
    STATUSTEXT saying why; unknown names get the STATUSTEXT only; nothing reaches the file; the
    vehicle holds its hover throughout."""
    v = vehicle
    f_name, f_old = "MPC_XY_CRUISE", 3.75       # REAL32, range 0..20
    i_name, i_old = "COM_OBL_RC_ACT", 5         # INT32, range 0..7 (5 = Hold)
    for name, value, t in ((f_name, f_old, REAL32), (i_name, i_old, INT32)):
        m = gcs.set_param(v, name, value, t)
        assert m is not None and gcs.decode_param(m.param_value, m.param_type) == value
    gcs.takeoff_to_hover(v, truth)
    ref_alt, _ = _hover_reference(v, truth)
    file_before = stack.params_file.read_bytes()
    F32_MAX = badsetpoints.F32_MAX
    wrong, oor = "wrong type", "out of range"
    cases = [
        # float parameter
        (f_name, 1000.0, REAL32, oor), (f_name, -1.0, REAL32, oor),
        (f_name, 20.01, REAL32, oor), (f_name, NAN, REAL32, oor),
        (f_name, INF, REAL32, oor), (f_name, -INF, REAL32, oor), (f_name, F32_MAX, REAL32, oor),
        (f_name, gcs.encode_param(3, INT32), INT32, wrong),
        (f_name, 3.0, M.MAV_PARAM_TYPE_UINT8, wrong), (f_name, 3.0, 0, wrong),
        (f_name, 3.0, M.MAV_PARAM_TYPE_INT64, wrong), (f_name, 3.0, M.MAV_PARAM_TYPE_REAL64, wrong),
        (f_name, 3.0, 255, wrong),
        # integer parameter: pymavlink's REAL32 (C-cast) and bytewise INT32 encodings
        (i_name, 8.0, REAL32, oor), (i_name, -1.0, REAL32, oor), (i_name, 1.5, REAL32, wrong),
        (i_name, NAN, REAL32, wrong), (i_name, INF, REAL32, wrong), (i_name, 3e9, REAL32, wrong),
        (i_name, gcs.encode_param(8, INT32), INT32, oor),
        (i_name, gcs.encode_param(-1, INT32), INT32, oor),
        (i_name, gcs.encode_param(2**31 - 1, INT32), INT32, oor),
        (i_name, NAN, INT32, oor),                           # bits 0x7FC00000
        (i_name, _bits_as_float(0xFF), M.MAV_PARAM_TYPE_INT8, oor),    # −1
        (i_name, _bits_as_float(0x08), M.MAV_PARAM_TYPE_UINT8, oor),   # 8
        (i_name, 3.0, M.MAV_PARAM_TYPE_UINT64, wrong), (i_name, 3.0, M.MAV_PARAM_TYPE_INT64, wrong),
    ]
    unknown = [b"NO_SUCH_PARAM", b"ABCDEFGHIJKLMNOP", b"", b"\xff\xfe\x80", b"mpc_xy_cruise"]
    w = Watch(v, truth, keep=("PARAM_VALUE",))
    t0 = v.sim_time_s()
    for name, slot, wire, why in cases:
        m = w.exchange(lambda: _raw_param_set(v, name.encode(), slot, wire),
                       lambda m: gcs.param_id(m) == name)
        assert m is not None, f"PARAM_SET {name} {slot!r} type {wire} not answered"
        old, old_type = (f_old, REAL32) if name == f_name else (i_old, INT32)
        assert m.param_type == old_type, f"{name} {slot!r}/{wire}: echo type {m.param_type}"
        assert gcs.decode_param(m.param_value, m.param_type) == old, \
            f"{name} {slot!r}/{wire}: value now {gcs.decode_param(m.param_value, m.param_type)}"
    for name in unknown:
        _raw_param_set(v, name, 1.0, REAL32)
        w.run_for(0.2)
    # Addressed to another system: not ours to answer or apply.
    _raw_param_set(v, f_name.encode(), 7.0, REAL32, target=99)
    w.run_for(1.0)

    echoes = [m for t, m in w.kept if t >= t0]
    for name in (f_name, i_name):
        n_sent = sum(c[0] == name for c in cases)
        n_echo = sum(gcs.param_id(m) == name for m in echoes)
        assert n_echo == n_sent, f"{name}: {n_echo} PARAM_VALUEs for {n_sent} refused sets"
    assert len(echoes) == len(cases), "PARAM_VALUE for an unknown name or another system"
    texts = _texts(w)
    for why in (oor, wrong):
        n = sum(c[3] == why for c in cases)
        got = sum(f"refused: {why}" in t for t in texts)
        assert got == n, f"{got} '{why}' refusal texts for {n} refusals: {texts}"
    assert sum("unknown parameter" in t for t in texts) == len(unknown), texts
    assert stack.params_file.read_bytes() == file_before, "a refused set reached the file"
    for name, old in ((f_name, f_old), (i_name, i_old)):
        m = gcs.read_param(v, name)
        assert m is not None and gcs.decode_param(m.param_value, m.param_type) == old
    _assert_kept_flying(w, ref_alt, (t0, v.sim_time_s()), "HOLD")


def test_bad_commands_answered_once_never_obeyed(stack, vehicle, truth):
    """COMMAND_LONGs with NaN, out-of-range and unknown values in flight: each gets exactly one
    COMMAND_ACK with a refusal (never ACCEPTED), and the hover goes on (a NaN flight
    termination or disarm obeyed would drop the vehicle)."""
    v = vehicle
    gcs.takeoff_to_hover(v, truth)
    ref_alt, _ = _hover_reference(v, truth)
    C = M
    cases = [
        (65000, (0,) * 7, {C.MAV_RESULT_UNSUPPORTED}),
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (2, 0, 0, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (NAN, 21196, 0, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_COMPONENT_ARM_DISARM, (-INF, 21196, 0, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_DO_FLIGHTTERMINATION, (NAN, 0, 0, 0, 0, 0, 0), {C.MAV_RESULT_FAILED}),
        (C.MAV_CMD_DO_FLIGHTTERMINATION, (-INF, 0, 0, 0, 0, 0, 0), {C.MAV_RESULT_FAILED}),
        (C.MAV_CMD_DO_SET_MODE, (1, 99, 0, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_DO_SET_MODE, (1, 4, 77, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_DO_SET_MODE, (NAN, NAN, NAN, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_MISSION_START, (1e9, 0, 0, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_DO_SET_MISSION_CURRENT, (-1, 0, 0, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, NAN, INF, 10), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, 95.0, 0, 10), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_SET_MESSAGE_INTERVAL, (NAN, 1000, 0, 0, 0, 0, 0), {C.MAV_RESULT_DENIED}),
        (C.MAV_CMD_SET_MESSAGE_INTERVAL, (99999, 1000, 0, 0, 0, 0, 0), {C.MAV_RESULT_FAILED}),
        (C.MAV_CMD_REQUEST_MESSAGE, (NAN, 0, 0, 0, 0, 0, 0), {C.MAV_RESULT_UNSUPPORTED}),
        (C.MAV_CMD_REQUEST_MESSAGE, (1e12, 0, 0, 0, 0, 0, 0), {C.MAV_RESULT_UNSUPPORTED}),
    ]
    w = Watch(v, truth, keep=("COMMAND_ACK",))
    t0 = v.sim_time_s()
    for cmd, p, want in cases:
        ack = w.exchange(lambda: v.mav.command_long_send(v.conn.target_system, 1, cmd, 0, *p),
                         lambda m: m.command == cmd)
        assert ack is not None, f"command {cmd} {p}: no COMMAND_ACK"
        assert ack.result in want, f"command {cmd} {p}: result {ack.result}, want {want}"
        assert (ack.target_system, ack.target_component) == (255, 190), \
            f"command {cmd}: ACK addressed to {ack.target_system}/{ack.target_component}"
    w.run_for(1.0)
    acks = [m for t, m in w.kept if t >= t0]
    assert len(acks) == len(cases), f"{len(acks)} COMMAND_ACKs for {len(cases)} commands"
    _assert_kept_flying(w, ref_alt, (t0, v.sim_time_s()), "HOLD")



def test_takeoff_below_the_ground_in_flight_does_not_descend(stack, vehicle, truth):
    v = vehicle
    gcs.takeoff_to_hover(v, truth)
    ref_alt, _ = _hover_reference(v, truth)
    w = Watch(v, truth, keep=("COMMAND_ACK",))
    ack = w.exchange(lambda: v.mav.command_long_send(v.conn.target_system, 1,
                                                      M.MAV_CMD_NAV_TAKEOFF, 0, -1, 0, 0, NAN,
                                                      NAN, NAN, -1e9),
                     lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF)
    assert ack is not None
    w.reset_band()
    w.run_for(3.0)
    print(f"\nNAV_TAKEOFF p7 = -1e9 in flight: result {ack.result}, height "
          f"{w.alt_min:.2f}..{w.alt_max:.2f} m (hover {ref_alt:.2f} m)")
    assert w.alt_min >= ref_alt - ALT_TOL_M, \
        f"descended to {w.alt_min:.2f} m on a take-off below the ground"


def test_bad_mission_uploads_refused_and_plan_kept(stack, vehicle, truth):
    """While the vehicle hovers in HOLD with a stored plan: counts above capacity, unknown
    mission types, items with frames, commands or parameters it cannot fly, out-of-sequence
    and wrong-type items, a second uploader, a stalled upload. Each refusal ends with the right
    MISSION_ACK result (one per refusal, to the sender), out-of-order items are re-requested as
    PX4 does, the stalled upload is cancelled after 5 s of vehicle time, and the stored plan is
    the same plan (items and opaque id) at the end; the hover goes on."""
    v = vehicle
    ts = v.conn.target_system
    plan = mission_plan()
    ack, _ = gcs.upload_mission(v, plan)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    plan_id = ack.opaque_id
    gcs.takeoff_to_hover(v, truth)
    ref_alt, _ = _hover_reference(v, truth)
    w = Watch(v, truth, keep=("MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_CURRENT"))
    t0 = v.sim_time_s()
    n_refusals = 0

    # Counts: above capacity (1000), and mission types that do not exist.
    for count, mtype, want in ((1001, 0, M.MAV_MISSION_NO_SPACE),
                               (65535, 0, M.MAV_MISSION_NO_SPACE),
                               (3, 3, M.MAV_MISSION_UNSUPPORTED),
                               (3, 99, M.MAV_MISSION_UNSUPPORTED)):
        n = len(w.kept)
        ack = w.exchange(lambda: v.mav.mission_count_send(ts, 1, count, mtype), is_ack)
        assert ack is not None and ack.type == want, f"count {count} type {mtype}: {ack}"
        assert ack.mission_type == mtype
        assert not any(m.get_type() == "MISSION_REQUEST_INT" for _, m in w.kept[n:]), \
            f"count {count} type {mtype}: items requested"
        n_refusals += 1

    # Items the vehicle cannot fly: the upload ends at the bad item with its error.
    it = gcs.mission_item_int

    def wp(**kw):
        args = dict(x=HOME_LAT_E7 + 180, y=HOME_LON_E7, z=3.0)
        args.update(kw)
        return it(1, M.MAV_CMD_NAV_WAYPOINT, **args)
    bad_items = [
        ("LOCAL_OFFSET_NED frame", wp(frame=M.MAV_FRAME_LOCAL_OFFSET_NED),
         M.MAV_MISSION_UNSUPPORTED_FRAME),
        ("BODY_FRD frame", wp(frame=M.MAV_FRAME_BODY_FRD), M.MAV_MISSION_UNSUPPORTED_FRAME),
        ("frame 99", wp(frame=99), M.MAV_MISSION_UNSUPPORTED_FRAME),
        ("unknown command", it(1, 9999, 0, 0, 0.0, frame=M.MAV_FRAME_MISSION),
         M.MAV_MISSION_UNSUPPORTED),
        ("fence vertex in a mission", it(1, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                         HOME_LAT_E7, HOME_LON_E7, 0.0, (4, 0, 0, 0),
                                         frame=M.MAV_FRAME_GLOBAL_INT),
         M.MAV_MISSION_UNSUPPORTED),
        ("loiter time NaN", it(1, M.MAV_CMD_NAV_LOITER_TIME, HOME_LAT_E7, HOME_LON_E7, 3.0,
                               (NAN, 0, 0, 0)), M.MAV_MISSION_INVALID_PARAM1),
        ("loiter time −5 s", it(1, M.MAV_CMD_NAV_LOITER_TIME, HOME_LAT_E7, HOME_LON_E7, 3.0,
                                (-5, 0, 0, 0)), M.MAV_MISSION_INVALID_PARAM1),
        ("speed 1e6 m/s", it(1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0.0, (1, 1e6, -1, 0),
                             frame=M.MAV_FRAME_MISSION), M.MAV_MISSION_INVALID_PARAM2),
        ("altitude inf", wp(z=INF), M.MAV_MISSION_INVALID_PARAM7),
        ("latitude 95°", it(1, M.MAV_CMD_NAV_WAYPOINT, 950_000_000, HOME_LON_E7, 3.0),
         M.MAV_MISSION_INVALID_PARAM5_X),
        ("longitude 200°", it(1, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_E7, 2_000_000_000, 3.0),
         M.MAV_MISSION_INVALID_PARAM6_Y),
        ("20 km away", it(1, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_E7 + 1_800_000, HOME_LON_E7, 3.0),
         M.MAV_MISSION_INVALID_PARAM5_X),
        ("pose with |q| = 2", it(1, 52100, HOME_LAT_E7, HOME_LON_E7, 3.0, (2, 0, 0, 0)),
         M.MAV_MISSION_INVALID_PARAM1),
        ("pose with NaN q", it(1, 52100, HOME_LAT_E7, HOME_LON_E7, 3.0, (1, NAN, 0, 0)),
         M.MAV_MISSION_INVALID_PARAM2),
    ]
    for label, bad, want in bad_items:
        ack, requested = upload_with_bad(w, v, plan, 1, bad)
        assert ack is not None, f"{label}: no MISSION_ACK (requested {requested})"
        assert ack.type == want, f"{label}: MISSION_ACK {ack.type}, want {want}"
        # Item 0 then the bad item 1, each perhaps asked twice (the 250 ms re-request races a
        # slow answer), and never item 2: the transfer ends at the bad item.
        assert sorted(set(requested)) == [0, 1] and requested == sorted(requested), \
            f"{label}: requested {requested}"
        n_refusals += 1

    # Out of sequence: the vehicle asks again for the item it expects (PX4), then completes.
    n = len(w.kept)
    m = w.exchange(lambda: v.mav.mission_count_send(ts, 1, len(plan), 0), is_request(0))
    assert m is not None
    m = w.exchange(lambda: send_item(v, plan[2]), is_request(0))
    assert m is not None, "item 2 for request 0 not answered by a re-request of 0"
    # An item of another mission type in a mission upload is not this transfer's: ignored.
    m = w.exchange(lambda: send_item(v, plan[0], mission_type=1), is_request(0), 0.6)
    assert m is not None, "no re-request after a wrong-type item"
    for seq in range(len(plan)):
        m = w.exchange(lambda seq=seq: send_item(v, plan[seq]),
                       lambda m: is_ack(m) or is_request(seq + 1)(m))
        assert m is not None
    assert is_ack(m) and m.type == M.MAV_MISSION_ACCEPTED and m.opaque_id == plan_id, m

    # A second ground station (system 250) starting an upload while one is running: ERROR to it,
    # the first transfer goes on.
    mod, enc2 = badframes.encoder(src_system=250, src_component=190)
    sender = badframes.RawSender()
    try:
        m = w.exchange(lambda: v.mav.mission_count_send(ts, 1, len(plan), 0), is_request(0))
        assert m is not None
        other = enc2.mission_count_encode(ts, 1, 2, 0).pack(enc2)
        ack = w.exchange(lambda: sender.send(bytes(other), stack.ports.api_local),
                         lambda m: is_ack(m) and m.target_system == 250)
        assert ack is not None and ack.type == M.MAV_MISSION_ERROR, f"second uploader: {ack}"
        n_refusals += 1

        # The first (ours) stalls after item 0: re-requests every 250 ms, cancelled after 5 s.
        n0 = len(w.kept)
        m = w.exchange(lambda: send_item(v, plan[0]), is_request(1))
        assert m is not None
        # Vehicle time of the request that answered item 0 (when the autopilot took it), as
        # noted on arrival, in order with the telemetry around it.
        t_last = next(t for t, k in w.kept[n0:] if k is m)
        n = len(w.kept)
        ack = w.exchange(lambda: None, lambda m: is_ack(m) and m.target_system == 255, 8.0)
    finally:
        sender.close()
    assert ack is not None and ack.type == M.MAV_MISSION_OPERATION_CANCELLED, f"stall: {ack}"
    t_cancel = next(t for t, m in w.kept[n:] if m is ack)
    retries = sum(is_request(1)(m) for _, m in w.kept[n:])
    print(f"\nstalled upload: {retries} re-requests, cancelled {t_cancel - t_last:.2f} s after "
          "the last item")
    assert 5.0 - EARLY_S <= t_cancel - t_last <= 5.0 + LATE_S, \
        f"cancelled after {t_cancel - t_last:.2f} s"
    assert 15 <= retries <= 21, f"{retries} re-requests in 5 s (PX4: every 250 ms)"
    assert w.text_seen("operation timeout")
    n_refusals += 1

    # Strays: an item with no upload running, a download request past the end, a clear of a
    # type that does not exist, a current item past the end.
    n = len(w.kept)
    send_item(v, plan[1])
    w.run_for(0.3)
    assert not any(is_ack(m) for _, m in w.kept[n:]), "item without an upload answered"
    ack = w.exchange(lambda: v.mav.mission_request_int_send(ts, 1, 99, 0), is_ack)
    assert ack is not None and ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    ack = w.exchange(lambda: v.mav.mission_clear_all_send(ts, 1, 7), is_ack)
    assert ack is not None and ack.type == M.MAV_MISSION_UNSUPPORTED
    cur = w.exchange(lambda: v.mav.mission_set_current_send(ts, 1, 50),
                     lambda m: m.get_type() == "MISSION_CURRENT")
    assert cur is not None and cur.seq != 50
    assert w.text_seen("Mission set current 50 refused")
    n_refusals += 2           # the two ACKs; SET_CURRENT is answered by MISSION_CURRENT

    acks = [m for t, m in w.kept if t >= t0 and is_ack(m) and m.type != M.MAV_MISSION_ACCEPTED]
    assert len(acks) == n_refusals, f"{len(acks)} refusal ACKs for {n_refusals} refusals"
    _assert_kept_flying(w, ref_alt, (t0, v.sim_time_s()), "HOLD")
    got = gcs.download_mission(v)
    assert got is not None and [(g.seq, g.command, g.x, g.y) for g in got] == \
        [(p["seq"], p["command"], p["x"], p["y"]) for p in plan], "stored plan changed"
    v.mav.mission_request_list_send(ts, 1, 0)
    cnt = v.recv("MISSION_COUNT", timeout=3)
    assert cnt is not None and cnt.opaque_id == plan_id, "plan id changed"

    # Count 0 is not a refusal: PX4 accepts it and clears the plan.
    ack = w.exchange(lambda: v.mav.mission_count_send(ts, 1, 0, 0), is_ack)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    assert gcs.download_mission(v) == []
