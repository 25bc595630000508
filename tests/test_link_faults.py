"""Flight cards: link and process faults in flight. Each says what the vehicle did, and checks
against the simulator's ground truth that it was safe.

- Offboard setpoint stream stops → after COM_OF_LOSS_T the COM_OBL_RC_ACT action (default:
  hold in place; Land: descend and disarm on the ground), never a flyaway.
- GCS heartbeats stop → after COM_DL_LOSS_T the NAV_DLL_ACT action (default: nothing; Return:
  back over home, land, disarm).
- The simulator is SIGKILLed in flight → the autopilot notices the plant is gone, disarms, and
  keeps the ground station informed; when a simulator is back it reconnects and flies again.
- The autopilot is SIGKILLed on the ground and restarted → its parameters (and mission) are
  still there and it flies with them.

Timing tolerances: a failsafe is judged against the simulator clock of the last valid input
(read from a truth sample right after sending it) and the autopilot's HEARTBEAT announcing the
change (sent at once on a mode change, stamped with the newest telemetry time before it), so
the measured delay trails the timeout by a few control ticks: measured 0.98-1.00 s for a 1 s
timeout; the window is −0.1/+0.15 s.
"""
import time

import pytest
from pymavlink import mavutil

from harness import gcs
from harness.watch import Watch, custom_mode

M = mavutil.mavlink
INT32, REAL32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32
#: DESIGN §8 tracking floor: a vehicle that holds must stay this close to where it was.
HOLD_TOL_M = 0.05
#: Failsafe delay window around the timeout [s] (module docs).
EARLY_S, LATE_S = 0.10, 0.15


def _set(v, name, value, ptype):
    m = gcs.set_param(v, name, value, ptype)
    assert m is not None, f"PARAM_SET {name} not echoed"
    assert gcs.decode_param(m.param_value, m.param_type) == pytest.approx(value), \
        f"{name} = {gcs.decode_param(m.param_value, m.param_type)}, wanted {value}"


def _truth_now_s(truth):
    return gcs.fresh_truth(truth).time_usec * 1e-6


class Stream:
    """A 20 Hz SET_POSITION_TARGET_LOCAL_NED stream; remembers the sim time of its last send."""

    def __init__(self, v, truth, p_ned):
        self.v, self.truth, self.p = v, truth, p_ned
        self.last_s = None

    def __call__(self):
        self.v.send_position_ned(*self.p)
        self.last_s = _truth_now_s(self.truth)


def _offboard_at(v, truth, w, p_ned, settle_s=1.0):
    """Prime a position stream, switch to OFFBOARD, stream `settle_s` more."""
    s = Stream(v, truth, p_ned)
    w.run_for(0.5, each=s)
    assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    w.run_until(lambda: w.mode_is("OFFBOARD"), 3.0, each=s)
    w.run_for(settle_s, each=s)
    return s


def _ground_height(truth):
    """Height of the resting vehicle's centre above the truth origin [m]."""
    truth.wait()
    return gcs.altitude_up(truth)


@pytest.mark.parametrize("action, expect", [(None, "HOLD"), (4, "LAND")],
                         ids=["default-hold", "land"])
def test_offboard_stream_loss(stack, vehicle, truth, action, expect):
    """The script stops streaming in OFFBOARD. Default (COM_OBL_RC_ACT 0, Position: without RC
    PX4 falls back to a hold): the vehicle holds where it was, armed, within the tracking
    floor. COM_OBL_RC_ACT 4: it lands where it was and disarms on the ground."""
    v, w = vehicle, Watch(vehicle, truth)
    if action is not None:
        _set(v, "COM_OBL_RC_ACT", action, INT32)
    ground = _ground_height(truth)
    gcs.takeoff_to_hover(v, truth)
    lp = v.local_position()
    s = _offboard_at(v, truth, w, (lp.x, lp.y, lp.z))

    # The stream stops here.
    t_stop = s.last_s
    o = gcs.fresh_truth(truth)
    at_loss = (o.x, o.y)
    alt_loss = -o.z
    w.reset_band()
    if expect == "HOLD":
        w.run_for(5.0)
        assert w.mode_is("HOLD"), f"mode {w.last_heartbeat()}"
        assert all(armed for t, armed, _ in w.heartbeats if t >= t_stop), "disarmed"
        assert w.alt_min >= alt_loss - HOLD_TOL_M and w.alt_max <= alt_loss + HOLD_TOL_M, \
            f"altitude left {alt_loss:.3f} ± {HOLD_TOL_M}: {w.alt_min:.3f}..{w.alt_max:.3f}"
    else:
        w.run_until(lambda: w.disarmed_at(t_stop) is not None, 30.0)
    t_fs = w.first_change(t_stop, away_from="OFFBOARD")
    assert t_fs is not None
    assert w.heartbeats[[h[0] for h in w.heartbeats].index(t_fs)][2] == custom_mode(expect)
    dt = t_fs - t_stop
    assert 1.0 - EARLY_S <= dt <= 1.0 + LATE_S, f"failsafe {dt:.3f} s after the last setpoint"
    assert w.text_seen("offboard setpoints lost"), [t for _, t in w.texts]
    drift = w.horizontal_spread(about=at_loss)
    final = w.track[-1]
    print(f"\n{expect}: failsafe after {dt:.3f} s, horizontal drift {drift * 1000:.1f} mm, "
          f"altitude {w.alt_min:.3f}..{w.alt_max:.3f} m, final height {-final[3]:.3f} m "
          f"(ground {ground:.3f} m)")
    if expect == "HOLD":
        assert drift <= HOLD_TOL_M, f"drifted {drift:.3f} m while holding"
    else:
        # Landing straight down: the descent is a position-held vertical move, so the floor
        # applies to horizontal drift too; it ends resting on the ground and disarmed.
        assert drift <= HOLD_TOL_M, f"drifted {drift:.3f} m while landing"
        assert abs(-final[3] - ground) <= HOLD_TOL_M, \
            f"disarmed at {-final[3]:.3f} m, ground {ground:.3f} m"
        assert w.alt_max <= alt_loss + HOLD_TOL_M, "climbed after the loss"


def test_gcs_heartbeat_loss(stack, vehicle, truth):
    """Heartbeats stop. With the default NAV_DLL_ACT 0 nothing happens (PX4 SITL default);
    with NAV_DLL_ACT 2 (Return) the vehicle flies back over home after COM_DL_LOSS_T, lands
    there and disarms."""
    v, w = vehicle, Watch(vehicle, truth)
    _set(v, "COM_DL_LOSS_T", 5.0, REAL32)        # the minimum: keeps the card short
    ground = _ground_height(truth)
    o = gcs.fresh_truth(truth)
    home = (o.x, o.y)
    last_hb = [None]

    def heartbeat():
        v.heartbeat()
        last_hb[0] = _truth_now_s(truth)

    gcs.takeoff_to_hover(v, truth)
    w.run_for(1.0, each=heartbeat, every_sim_s=1.0)
    # Away from home: 1.5 m north in OFFBOARD, then HOLD there.
    lp = v.local_position()
    s = Stream(v, truth, (lp.x + 1.5, lp.y, lp.z))

    def both():
        s()
        if last_hb[0] is None or s.last_s - last_hb[0] >= 1.0:
            heartbeat()
    w.run_for(0.5, each=both)
    assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    w.run_for(4.0, each=both)
    assert v.set_mode("HOLD") == M.MAV_RESULT_ACCEPTED
    w.run_for(1.0, each=heartbeat, every_sim_s=1.0)
    o = gcs.fresh_truth(truth)
    away = (o.x, o.y)
    assert abs(away[0] - home[0] - 1.5) < 0.1, f"not 1.5 m north of home: {away} vs {home}"

    # Default: heartbeats stop for 6 s (> COM_DL_LOSS_T); nothing happens.
    t_quiet = last_hb[0]
    w.reset_band()
    w.run_for(6.0)
    assert all(cm == custom_mode("HOLD") and armed for t, armed, cm in w.heartbeats
               if t >= t_quiet), "NAV_DLL_ACT 0 acted on the heartbeat loss"
    assert w.horizontal_spread(about=away) <= HOLD_TOL_M

    # Heartbeats back, NAV_DLL_ACT 2 (Return), heartbeats stop again.
    w.run_for(2.0, each=heartbeat, every_sim_s=1.0)
    _set(v, "NAV_DLL_ACT", 2, INT32)
    w.run_for(1.0, each=heartbeat, every_sim_s=1.0)
    t_stop = last_hb[0]
    w.reset_band()
    w.run_until(lambda: w.disarmed_at(t_stop) is not None, 40.0)
    t_fs = w.first_change(t_stop, to="RTL")
    assert t_fs is not None, f"no RTL: {[(round(t, 2), cm) for t, _, cm in w.heartbeats[-10:]]}"
    dt = t_fs - t_stop
    assert 5.0 - EARLY_S <= dt <= 5.0 + LATE_S, f"RTL {dt:.3f} s after the last heartbeat"
    assert w.text_seen("GCS link lost")
    final = w.track[-1]
    miss = ((final[1] - home[0]) ** 2 + (final[2] - home[1]) ** 2) ** 0.5
    print(f"\nRTL after {dt:.3f} s; landed {miss * 1000:.1f} mm from home, height "
          f"{-final[3]:.3f} m (ground {ground:.3f} m), altitude band "
          f"{w.alt_min:.3f}..{w.alt_max:.3f}")
    # Home is where it armed; RTL flies there at the current height and descends, so it lands
    # within the tracking floor of it, never above where it was.
    assert miss <= HOLD_TOL_M, f"landed {miss:.3f} m from home"
    assert abs(-final[3] - ground) <= HOLD_TOL_M
    assert w.alt_max <= -o.z + HOLD_TOL_M, "climbed on RTL"


def _plant_down_window(v, wall_s):
    """Everything the autopilot sends in `wall_s` of wall time (no sim time passes without a
    plant, so this is the one wait here that must be in wall time)."""
    got = []
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        m = v.conn.recv_match(blocking=True, timeout=0.1)
        if m is not None:
            got.append((time.monotonic(), m))
    return got


def test_sim_killed_in_flight_gcs_still_served(stack, vehicle, truth):
    """The simulator dies in flight: the autopilot must say so and keep answering the ground
    station (HEARTBEAT at 1 Hz showing it disarmed, parameters) while there is no plant."""
    v = vehicle
    gcs.takeoff_to_hover(v, truth)
    stack.sim.kill9()
    try:
        v.pump()
        v.mav.param_request_read_send(v.conn.target_system, 1, b"MIS_TAKEOFF_ALT", -1)
        got = _plant_down_window(v, 3.0)
    finally:
        stack.start_sim()
    hbs = [m for _, m in got if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1]
    texts = v.texts + [m.text for _, m in got if m.get_type() == "STATUSTEXT"]
    params = [m for _, m in got if m.get_type() == "PARAM_VALUE"]
    assert len(hbs) >= 2, f"{len(hbs)} HEARTBEATs in 3 s without a plant"
    assert not gcs.armed_flag(hbs[-1]), "still reports armed without a plant"
    assert any("Plant link lost" in t for t in texts), texts
    assert params, "PARAM_REQUEST_READ unanswered without a plant"


def _truth_run(truth, v, sim_s, wall_timeout=60.0):
    """Read truth (and drain the autopilot) for `sim_s` of the *simulator's* clock; returns the
    samples (time [s], north, east, down). Used where the autopilot's clock cannot be trusted."""
    o = gcs.fresh_truth(truth)
    t0 = o.time_usec * 1e-6
    out = [(t0, o.x, o.y, o.z)]
    deadline = time.monotonic() + wall_timeout
    while out[-1][0] - t0 < sim_s and time.monotonic() < deadline:
        v.pump()
        o = gcs.fresh_truth(truth)
        out.append((o.time_usec * 1e-6, o.x, o.y, o.z))
    return out


def test_sim_killed_in_flight_and_restarted_flies_again(stack, vehicle, truth):
    """The simulator dies at hover and a new one starts (its vehicle on the ground, its clock
    from 0). The autopilot must disarm ('Plant link lost'), leave the new vehicle alone (motors
    off: it stays where it rests), follow the new clock, re-initialise its estimate from the
    new sensors, and fly the new vehicle: a normal take-off to MIS_TAKEOFF_ALT above the new
    resting point, by ground truth."""
    v = vehicle
    gcs.takeoff_to_hover(v, truth)
    stack.sim.kill9()
    # No sim time exists while the simulator is dead: one second of wall time of outage.
    time.sleep(1.0)
    stack.start_sim()
    track = _truth_run(truth, v, 3.0)
    rest = track[0]
    moved = max(((n - rest[1]) ** 2 + (e - rest[2]) ** 2) ** 0.5 for _, n, e, _d in track)
    # The harness keeps the largest time_boot_ms it has seen; the new plant's clock started
    # again from zero, so forget the old one and read the vehicle's clock afresh.
    # Bracket the autopilot's clock between two readings of the simulator's, so that how long
    # this process takes between them (5 s of vehicle time per wall second here) cannot matter.
    v.time_boot_ms = 0
    sim_before = gcs.fresh_truth(truth).time_usec * 1e-6
    v.pump()
    v.recv(timeout=5.0)   # one message sent after sim_before at least
    sim_after = gcs.fresh_truth(truth).time_usec * 1e-6
    print(f"\nnew vehicle moved {moved:.3f} m in its first 3 s while disarmed; autopilot clock "
          f"{v.sim_time_s():.2f} s, simulator {sim_before:.2f}–{sim_after:.2f} s")
    assert moved <= 0.01, f"the disarmed autopilot moved the new vehicle {moved:.2f} m"
    # Telemetry trails the simulator by its interval (ATTITUDE at 100 Hz, a few frames).
    assert sim_before - 0.5 <= v.sim_time_s() <= sim_after + 0.05, \
        "autopilot clock not the new simulator's"
    w = Watch(v, truth)
    w.run_for(2.0)
    assert not any(armed for _, armed, _ in w.heartbeats), "armed after the plant was replaced"
    ground = gcs.altitude_up(truth)
    assert ground < 1.0, f"new simulator's vehicle not on the ground ({ground:.2f} m)"
    lp = v.local_position()
    assert max(abs(lp.vx), abs(lp.vy), abs(lp.vz)) < 0.1, \
        f"estimate moving ({lp.vx:.2f}, {lp.vy:.2f}, {lp.vz:.2f}) m/s while the vehicle rests"
    gcs.takeoff_to_hover(v, truth)


def test_autopilot_killed_on_ground_restarts_with_its_parameters_and_flies(stack, vehicle, truth):
    """kill -9 of the autopilot while the simulator runs on (vehicle on the ground): the new
    process loads the parameters the old one acknowledged and flies with them (the take-off
    height is the restored MIS_TAKEOFF_ALT, checked by ground truth)."""
    v = vehicle
    _set(v, "MIS_TAKEOFF_ALT", 2.0, REAL32)       # default 2.5
    _set(v, "MPC_XY_CRUISE", 3.75, REAL32)
    _set(v, "NAV_DLL_ACT", 1, INT32)
    truth.wait()
    t_kill = _truth_now_s(truth)
    stack.autopilot.kill9()
    stack.start_autopilot()
    v.wait_heartbeat(timeout=20)
    assert "unusable" not in stack.autopilot.log_text()
    for name, want in (("MIS_TAKEOFF_ALT", 2.0), ("MPC_XY_CRUISE", 3.75), ("NAV_DLL_ACT", 1)):
        m = gcs.read_param(v, name, timeout=5)
        assert m is not None and gcs.decode_param(m.param_value, m.param_type) == want, \
            f"{name} after restart: {m and gcs.decode_param(m.param_value, m.param_type)}"
    # The simulator ran on: the new autopilot's clock is the simulator's, not a fresh 0.
    v.wait_sim(0.5)
    assert v.sim_time_s() >= t_kill
    height, _ = gcs.takeoff_to_hover(v, truth)
    assert height == pytest.approx(2.0)
    assert v.land() == M.MAV_RESULT_ACCEPTED


def test_autopilot_killed_on_ground_keeps_its_mission(stack, vehicle):
    """PX4 keeps its plan in dataman across reboots; ours is in `<params>.mission`, written
    before the MISSION_ACK leaves, so a SIGKILL right after the upload loses nothing."""
    v = vehicle
    it = gcs.mission_item_int
    plan = [it(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 2.5, (0, 0, 0, float("nan"))),
            it(1, M.MAV_CMD_NAV_WAYPOINT, 280_653_180, -806_236_000, 3.0),
            it(2, M.MAV_CMD_NAV_LAND, 280_653_000, -806_236_000, 0.0)]
    ack, _ = gcs.upload_mission(v, plan)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    stack.autopilot.kill9()
    stack.start_autopilot()
    v.wait_heartbeat(timeout=20)
    got = gcs.download_mission(v)
    assert got is not None and len(got) == len(plan), \
        f"mission after restart: {None if got is None else len(got)} items, {len(plan)} uploaded"
    assert [g.command for g in got] == [p["command"] for p in plan]
    assert [(g.x, g.y, g.z) for g in got] == [(p["x"], p["y"], p["z"]) for p in plan]
