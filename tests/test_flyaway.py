"""Flight card: the fly-away sequence of issue 12, over MAVLink on the real binaries.

In OFFBOARD, a velocity-only SET_POSITION_TARGET_LOCAL_NED of 8 m/s up for 1 s, then a
position-only setpoint 1 m above the reported position (LOCAL_POSITION_NED) for 6 s, both
streamed at 20 Hz; five cycles. On main 423856c the velocity was taken as sent, the stop
reversed the commanded force and the vehicle tumbled and climbed away. With the envelope
(`guidance::envelope`) the climb is flown at MPC_Z_VEL_MAX_UP (3 m/s) and said once.

Judged on the simulator's ground truth: never more than 30° of tilt; every stop settled within
0.3 m of its setpoint. Settle time: a stop is judged from 4 s after it was commanded to its
end (6 s): the reference brakes from 3 m/s at MPC_ACC_DOWN_MAX (3 m/s², 1 s, 1.5 m, half a
metre past the setpoint) and returns with the smoother's 2 rad/s critically damped tracker
(≈ 2.5 s to within a few cm), so 4 s covers the manoeuvre with margin and leaves 2 s of hold
to judge; on main the vehicle is then tens of metres away.
"""
import math

from pymavlink import mavutil

from harness import gcs
from harness.watch import Watch

M = mavutil.mavlink
# Ignore position (1|2|4), acceleration (64|128|256), yaw (1024), yaw rate (2048).
MASK_VELOCITY = 0x0DC7
# Ignore velocity (8|16|32), acceleration, yaw and yaw rate.
MASK_POSITION = 0x0DF8
CYCLES = 5
CLIMB_S, STOP_S, SETTLE_S = 1.0, 6.0, 4.0


def _tilt_deg(q):
    """Angle between body down and NED down for an attitude (w, x, y, z) [deg]."""
    _w, x, y, _z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


def test_fly_away_sequence_is_flown_at_the_climb_limit(stack, vehicle, truth):
    v = vehicle
    sysid = v.conn.target_system
    gcs.takeoff_to_hover(v, truth, settle_s=1.0)
    w = Watch(v, truth, keep=("LOCAL_POSITION_NED",))
    hover = gcs.truth_position(truth)

    def send_position(p):
        v.mav.set_position_target_local_ned_send(
            int(v.sim_time_s() * 1000) & 0xFFFFFFFF, sysid, 1, M.MAV_FRAME_LOCAL_NED,
            MASK_POSITION, p[0], p[1], p[2], 0, 0, 0, 0, 0, 0, 0, 0)

    def send_climb():
        v.mav.set_position_target_local_ned_send(
            int(v.sim_time_s() * 1000) & 0xFFFFFFFF, sysid, 1, M.MAV_FRAME_LOCAL_NED,
            MASK_VELOCITY, 0, 0, 0, 0, 0, -8.0, 0, 0, 0, 0, 0)

    # Prime the stream (PX4 refuses OFFBOARD without a fresh setpoint), then switch.
    w.run_for(0.5, each=lambda: send_position(hover))
    assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    w.run_for(1.0, each=lambda: send_position(hover))
    t_start = v.sim_time_s()
    w.reset_band()

    worst_tilt = [0.0]

    def track_tilt():
        if truth.odometry is not None:
            worst_tilt[0] = max(worst_tilt[0], _tilt_deg(tuple(truth.odometry.q)))

    stops = []   # (start, end, setpoint, worst distance after SETTLE_S) per stop
    for _ in range(CYCLES):
        w.run_for(CLIMB_S, each=lambda: (send_climb(), track_tilt()))
        w.drain()
        lp = next((m for _t, m in reversed(w.kept) if m.get_type() == "LOCAL_POSITION_NED"),
                  None)
        assert lp is not None, "no LOCAL_POSITION_NED"
        target = (lp.x, lp.y, lp.z - 1.0)
        t0, t1 = w.run_for(STOP_S, each=lambda: (send_position(target), track_tilt()))
        settled = [math.dist((n, e, d), target) for t, n, e, d in w.track
                   if t0 + SETTLE_S <= t <= t1]
        assert settled, "no ground truth during the stop"
        stops.append((t0, t1, target, max(settled)))

    # Peak true climb rate over 0.2 s spans of the track.
    track = [p for p in w.track if p[0] >= t_start]
    peak_climb = 0.0
    j = 0
    for i, (t, _n, _e, d) in enumerate(track):
        while j < i and t - track[j][0] > 0.2:
            j += 1
        if t - track[j][0] >= 0.1:
            peak_climb = max(peak_climb, (track[j][3] - d) / (t - track[j][0]))
    limited = [text for _t, text in w.texts if "MPC_Z_VEL_MAX_UP" in text]
    worst_stop = max(s[3] for s in stops)
    print(f"\nfly-away x{CYCLES}: worst tilt {worst_tilt[0]:.1f}°, peak climb "
          f"{peak_climb:.2f} m/s, stops settled within "
          f"{', '.join(f'{s[3]:.3f}' for s in stops)} m; texts {limited}")
    assert worst_tilt[0] <= 30.0, f"tilted {worst_tilt[0]:.1f}°"
    assert worst_stop <= 0.3, f"a stop {worst_stop:.2f} m from its setpoint after {SETTLE_S} s"
    assert peak_climb <= 3.3, f"climbed at {peak_climb:.2f} m/s (MPC_Z_VEL_MAX_UP is 3)"
    assert limited == ["Offboard vel limited to 3.0 m/s (MPC_Z_VEL_MAX_UP)"], w.texts
    assert w.mode_is("OFFBOARD"), "left OFFBOARD"
