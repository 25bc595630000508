"""Flight card: bad input in flight. Garbage on the wire and NaN setpoints change nothing.

The vehicle takes off and hovers; then the test throws at its real UDP ports what a broken
radio, a fuzzer or a buggy script produces, and checks against ground truth that it keeps
flying: HEARTBEATs keep coming at 1 Hz, it stays armed and in its mode, it holds its altitude,
and it still answers valid commands afterwards (DESIGN §8: "bad input never crashes the
autopilot"). Every corrupted frame is a copy of a forced disarm or flight termination, so a
parser that ever let one through would drop the vehicle out of the sky.

Altitude tolerance: the hover is measured before the disturbance (same vehicle, same noise),
and must stay within 0.05 m of that mean: the DESIGN §8 tracking floor. The undisturbed hover
spreads about 2 mm (measured), and anything accepted by mistake is far larger (a disarm or
termination falls 2.5 m within a second; an accepted NaN or 1e9 m setpoint diverges at once;
even 50 ms of a 1e9 m setpoint between two valid ones moves the vehicle centimetres).
"""
import math
import time

from pymavlink import mavutil

from harness import badframes, gcs
from harness.vehicle import PX4_MODES

M = mavutil.mavlink
NAN, INF = float("nan"), float("inf")
ALT_TOL_M = 0.05


def _custom_mode(name):
    main, sub = PX4_MODES[name]
    return (main << 16) | (sub << 24)


class Watch:
    """What the autopilot says while the disturbance runs: heartbeats (count, armed, mode),
    STATUSTEXTs, and the truth altitude band."""

    def __init__(self, v, truth):
        self.v, self.truth = v, truth
        self.heartbeats = []
        self.texts = []
        self.alt_min, self.alt_max = INF, -INF

    def step(self, wall_s=0.02):
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            m = self.v.recv(timeout=max(0.001, end - time.monotonic()))
            if m is None:
                break
            t = m.get_type()
            if t == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.heartbeats.append((self.v.sim_time_s(), gcs.armed_flag(m), m.custom_mode))
            elif t == "STATUSTEXT":
                self.texts.append(m.text)
        up = gcs.altitude_up(self.truth)
        self.alt_min, self.alt_max = min(self.alt_min, up), max(self.alt_max, up)

    def run_for(self, sim_s, each=None, every_sim_s=0.05):
        """Watch for `sim_s` of vehicle time, calling `each()` every `every_sim_s`."""
        self.v.pump()
        t0 = self.v.sim_time_s()
        next_t = t0
        deadline = time.monotonic() + sim_s * 5 + 60
        while self.v.sim_time_s() - t0 < sim_s:
            assert time.monotonic() < deadline, "vehicle clock stalled"
            if each is not None and self.v.sim_time_s() >= next_t:
                each()
                next_t += every_sim_s
            self.step()
        return t0, self.v.sim_time_s()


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
    try:
        window = w.run_for(4.0, each=burst)
        while queue:
            burst()
            w.step()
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


def test_nan_setpoints_refused_in_offboard(stack, vehicle, truth):
    """In OFFBOARD with a valid hover stream, NaN/inf/out-of-range setpoints of every kind are
    refused (STATUSTEXT) and never flown; a stream of *only* bad setpoints is no proof of
    life: the offboard-loss failsafe takes over within COM_OF_LOSS_T and the vehicle holds."""
    gcs.takeoff_to_hover(vehicle, truth)
    lp = vehicle.local_position()
    hover = (lp.x, lp.y, lp.z)
    ref_alt, _ = _hover_reference(vehicle, truth)

    last_good = [0.0]

    def good():
        vehicle.send_position_ned(*hover)
        # Vehicle time now, from the simulator (our telemetry clock may trail by its backlog).
        last_good[0] = gcs.fresh_truth(truth).time_usec * 1e-6

    ts = vehicle.conn.target_system
    mav = vehicle.mav
    mask_pos = 3576        # position only (yaw and yaw rate ignored)
    mask_vel = 3527        # velocity only (0b1101_1100_0111)
    bad_setpoints = [
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 1, mask_pos, NAN, hover[1],
                                                        hover[2], 0, 0, 0, 0, 0, 0, 0, 0),
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 1, mask_pos, hover[0],
                                                        hover[1], NAN, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 1, mask_pos, hover[0],
                                                        hover[1], INF, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 1, mask_pos, hover[0],
                                                        hover[1], -1e9, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 1, mask_vel, 0, 0, 0,
                                                        0, 0, NAN, 0, 0, 0, 0, 0),
        # Yaw used (bit 1024 clear) and NaN.
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 1, 2552, hover[0], hover[1],
                                                        hover[2], 0, 0, 0, 0, 0, 0, NAN, 0),
        lambda: mav.set_attitude_target_send(0, ts, 1, 0b00000111, [NAN, 0, 0, 0], 0, 0, 0,
                                             0.5, [0, 0, 0]),
        lambda: mav.set_attitude_target_send(0, ts, 1, 0b00100111, [1, 0, 0, 0], 0, 0, 0,
                                             0, [0, 0, NAN]),
        lambda: vehicle.send_pose(0, (hover[0], hover[1], NAN), (0, 0, 0), (0, 0, 0),
                                  (1, 0, 0, 0), (0, 0, 0)),
        # Frames PX4 refuses: BODY_OFFSET_NED (9), and BODY_NED with a position only (what
        # MAVProxy's `position` command sends: PX4 never takes a BODY_NED position).
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 9, mask_pos, 0.5, 0, 0,
                                                        0, 0, 0, 0, 0, 0, 0, 0),
        lambda: mav.set_position_target_local_ned_send(0, ts, 1, 8, mask_pos, 0.5, 0, 0,
                                                        0, 0, 0, 0, 0, 0, 0, 0),
        # Valid CRC, payload cut after x (MAVLink 2 trimming): the rest reads as zeros, so
        # type_mask 0 (use everything) and frame 0 (GLOBAL): refused, not a fly-to-origin.
        lambda: vehicle.conn.write(badframes.retrim_v2(bytes(
            mav.set_position_target_local_ned_encode(0, ts, 1, 1, mask_pos, hover[0], hover[1],
                                                     hover[2], 0, 0, 0, 0, 0, 0, 0, 0)
            .pack(mav)), 8)),
    ]
    k = [0]

    def bad():
        bad_setpoints[k[0] % len(bad_setpoints)]()
        k[0] += 1

    def good_with_nan_ignored():
        # NaN only in fields the mask says to ignore (velocity, acceleration, yaw, yaw rate):
        # valid, as PX4 reads them (some clients fill unused fields with NaN).
        mav.set_position_target_local_ned_send(0, ts, 1, 1, mask_pos, *hover,
                                               NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        last_good[0] = gcs.fresh_truth(truth).time_usec * 1e-6

    w = Watch(vehicle, truth)
    # Prime the stream, then switch (PX4 refuses OFFBOARD without a fresh setpoint).
    w.run_for(0.5, each=good)
    assert vehicle.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    w.run_for(1.0, each=good)
    # Not over-strict: 2.5 s (> COM_OF_LOSS_T) of setpoints with NaN in ignored fields only
    # keep OFFBOARD alive.
    window = w.run_for(2.5, each=good_with_nan_ignored)
    _assert_kept_flying(w, ref_alt, window, "OFFBOARD")

    # Phase 1: every bad kind, 3 per valid setpoint, for 4 s of vehicle time.
    def mixed():
        good()
        for _ in range(3):
            bad()
    w.texts.clear()
    window = w.run_for(4.0, each=mixed)
    assert k[0] >= 2 * len(bad_setpoints)
    _assert_kept_flying(w, ref_alt, window, "OFFBOARD")
    assert any("NaN/inf" in t for t in w.texts), f"no refusal text: {w.texts}"
    assert any("out of range" in t for t in w.texts), f"no range refusal text: {w.texts}"
    assert any("frame unsupported" in t for t in w.texts), f"no frame refusal text: {w.texts}"

    # Phase 2: only bad setpoints. COM_OF_LOSS_T = 1 s after the last *valid* one, OFFBOARD
    # must end (announced by an immediate HEARTBEAT) into the failsafe hold (COM_OBL_RC_ACT 0
    # = Position → hold without RC), still armed, still at altitude. The send time is the
    # simulator's clock from a truth sample just read, and the heartbeat's is the newest
    # telemetry stamp before it, which trails by a few ticks (measured 0.98-1.00 s):
    # 1.0 s −0.1/+0.15 s.
    w.heartbeats.clear()
    w.alt_min, w.alt_max = INF, -INF
    w.run_for(3.0, each=bad)
    left = [t for t, _, cm in w.heartbeats if cm != _custom_mode("OFFBOARD")]
    assert left, "still in OFFBOARD on a stream of refused setpoints"
    dt = left[0] - last_good[0]
    assert 0.9 <= dt <= 1.15, f"offboard loss {dt:.2f} s after the last valid setpoint"
    assert all(armed for _, armed, _ in w.heartbeats)
    assert w.alt_min >= ref_alt - ALT_TOL_M and w.alt_max <= ref_alt + ALT_TOL_M, \
        f"altitude left {ref_alt:.2f} ± {ALT_TOL_M} m: {w.alt_min:.3f}..{w.alt_max:.3f}"
    assert stack.autopilot.alive()
    assert vehicle.land() == M.MAV_RESULT_ACCEPTED
