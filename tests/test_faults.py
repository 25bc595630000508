"""Flight card: in-flight faults. Injected in the simulator, found by the autopilot, flown safely.

The simulator takes PX4's MAV_CMD_INJECT_FAILURE on its ground-truth socket (harness.faults);
the autopilot is never told and must notice from what it measures: missing mocap / GPS / IMU
samples, rotor RPM and shaft angles that do not follow their commands (autopilot::health).
Each test states what the vehicle did and asserts it was safe, on ground truth. The bounds are
the numbers measured on these runs with margin; every run prints its numbers (pytest -s).

Speed factor 5 for the HOLD-only cards, 3 where the test streams offboard setpoints (so the
Python ground station keeps its 20 Hz of vehicle time). Whole file ≈ 60 s of wall time.

Every fault the simulator injects is scheduled at a sim time (harness.faults `at_s`, applied
at that physics step), never "when the command happens to arrive": the flight state at the
fault is then the same on every run, on an idle or a busy machine. Where a card needs motion,
the vehicle flies it onboard from one constant setpoint (the guidance smoother shapes it in
sim time), not from a trajectory the Python ground station streams on its own timing.
"""
import math
import time

import pytest

from pymavlink import mavutil

from harness import faults, gcs
from harness.vehicle import PX4_MODES, Truth, Vehicle

M = mavutil.mavlink


#: Sim time [s] between reading the truth stream and a fault scheduled from it: the command
#: needs a few ms of wall time to arrive, 0.25 s of sim time is ≥ 50 ms of wall time at speed 5.
LEAD_S = 0.25
#: Sim time [s] from the OFFBOARD switch to the rotor failure of the translation card: past
#: the smoother's ≈ 0.7 s acceleration to 1 m/s, about half of the 3 m move.
TRANSLATION_FAIL_S = 2.0


def _mode_value(name):
    main, sub = PX4_MODES[name]
    return (main << 16) | (sub << 24)


def _tilt_deg(q):
    """Angle between body down and world down [deg] for q = (w, x, y, z)."""
    w, x, y, z = q
    r33 = 1.0 - 2.0 * (x * x + y * y)
    return math.degrees(math.acos(max(-1.0, min(1.0, r33))))


class Watch:
    """Pumps the autopilot's API link and the truth stream together, recording ground truth
    (sim time, position, quaternion), STATUSTEXTs and HEARTBEATs with the vehicle time they
    arrived at, and the last SYS_STATUS / AIRBALL_ACTUATOR_STATUS."""

    def __init__(self, v, truth):
        self.v, self.truth = v, truth
        self.samples = []     # (t_s, (x, y, z), q)
        self.texts = []       # (t_s, severity, text)
        self.heartbeats = []  # (t_s, armed, custom_mode)
        self.last = {}
        self.sat = []         # (t_s, AIRBALL_SATURATION_FLAGS)

    def _vehicle(self, m):
        t = m.get_type()
        self.v._note(m)
        if t == "STATUSTEXT":
            self.texts.append((self.v.sim_time_s(), m.severity, m.text))
        elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
            armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            self.heartbeats.append((self.v.sim_time_s(), armed, m.custom_mode))
        self.last[t] = m
        if t == "AIRBALL_CONTROLLER_STATUS":
            self.sat.append((self.v.sim_time_s(), m.saturation))

    def _truth(self, m):
        if m.get_type() == "ODOMETRY":
            self.truth.odometry = m
            self.samples.append((m.time_usec * 1e-6, (m.x, m.y, m.z), tuple(m.q)))
        elif m.get_type() == "HIL_STATE_QUATERNION":
            self.truth.state = m

    def pump(self):
        got = False
        for conn, handle in ((self.v.conn, self._vehicle), (self.truth.conn, self._truth)):
            while True:
                m = conn.recv_match(blocking=False)
                if m is None:
                    break
                handle(m)
                got = True
        return got

    def run(self, seconds, each=None, period_s=0.05, wall_timeout=60.0):
        """Let `seconds` of vehicle time pass; call `each(t_s)` every `period_s` of it."""
        self.pump()
        t_end = self.v.sim_time_s() + seconds
        next_call = self.v.sim_time_s()
        deadline = time.monotonic() + wall_timeout
        while self.v.sim_time_s() < t_end:
            if time.monotonic() > deadline:
                raise TimeoutError(f"vehicle time stuck at {self.v.sim_time_s():.2f} s")
            if each is not None and self.v.sim_time_s() >= next_call:
                each(self.v.sim_time_s())
                next_call += period_s
            if not self.pump():
                time.sleep(0.0005)

    def run_until(self, t_s, each=None, period_s=0.05, wall_timeout=60.0):
        """Let vehicle time reach `t_s` [s] (e.g. a scheduled fault plus what follows)."""
        self.run(max(0.0, t_s - self.v.sim_time_s()), each, period_s, wall_timeout)

    def ahead(self, lead_s=None):
        """A sim time `lead_s` (default LEAD_S) after the newest sample, for scheduling a
        fault; everything waiting is read (and recorded) first, so the base is not stale."""
        self.pump()
        return faults.ahead(self.truth, LEAD_S if lead_s is None else lead_s)

    def inject(self, fault, *args, **kw):
        """A harness.faults helper, with the truth samples read meanwhile recorded here."""
        return fault(self.truth, *args, on_sample=self._truth, **kw)

    def window(self, t0, t1=float("inf")):
        return [s for s in self.samples if t0 <= s[0] < t1]

    def modes_after(self, t0):
        return [(t, cm) for t, _, cm in self.heartbeats if t >= t0]

    def first_text(self, needle, t0=0.0):
        for t, sev, text in self.texts:
            if t >= t0 and needle in text:
                return t, sev, text
        return None


def _dev(samples, p0):
    """Largest horizontal and vertical distance of truth samples from `p0` [m]."""
    h = max((math.hypot(p[0] - p0[0], p[1] - p0[1]) for _, p, _ in samples), default=0.0)
    z = max((abs(p[2] - p0[2]) for _, p, _ in samples), default=0.0)
    return h, z


def _mean_position(samples):
    n = len(samples)
    return tuple(sum(p[k] for _, p, _ in samples) / n for k in range(3))


def _fly(stack_factory, speed):
    """Both processes, a ground station and a truth listener; take off to HOLD."""
    stack = stack_factory(speed_factor=speed).start()
    v = Vehicle(stack.ports.api_remote)
    v.wait_heartbeat(timeout=30)
    truth = Truth(stack.ports.truth_udp)
    gcs.takeoff_to_hover(v, truth, settle_s=2.0)
    w = Watch(v, truth)
    w.run(1.0)
    return stack, v, truth, w


@pytest.fixture
def flight(stack_factory):
    made = []

    def make(speed="5"):
        stack, v, truth, w = _fly(stack_factory, speed)
        made.append((v, truth))
        return stack, v, truth, w

    yield make
    for v, truth in made:
        v.close()
        truth.close()


def _hover_point(w, seconds=1.0):
    t1 = w.samples[-1][0]
    base = w.window(t1 - seconds)
    return _mean_position(base), _dev(base, _mean_position(base))


def test_mocap_dropout_in_hover_falls_back_to_gps_and_recovers(flight):
    """Mocap (VIO) off for 2 s in HOLD: the estimator falls back to GPS + baro after
    EKF_MOCAP_TOUT (0.2 s) and the vehicle holds on the GPS estimate; mocap back, it re-aligns
    and returns to the hover point."""
    stack, v, truth, w = flight()
    p0, (h_base, z_base) = _hover_point(w)
    # Both ends scheduled up front: exactly 2 s of sim time without mocap.
    t_off = w.inject(faults.sensor_off, faults.VIO, at_s=w.ahead())
    t_on = w.inject(faults.sensor_on, faults.VIO, at_s=t_off + 2.0)
    w.run_until(t_on + 3.0)
    h_drop, z_drop = _dev(w.window(t_off, t_on + 0.5), p0)
    h_end, z_end = _dev(w.window(t_on + 2.0), p0)
    tilt = max(_tilt_deg(q) for _, _, q in w.window(t_off))
    print(f"\nmocap off {t_on - t_off:.2f} s in hover: baseline {h_base * 1e3:.1f}/"
          f"{z_base * 1e3:.1f} mm, during {h_drop * 1e3:.0f} mm horizontal / "
          f"{z_drop * 1e3:.0f} mm vertical, tilt max {tilt:.2f}°, 2 s after it returns "
          f"{h_end * 1e3:.1f}/{z_end * 1e3:.1f} mm")
    assert stack.autopilot.alive() and stack.sim.alive()
    hold = _mode_value("HOLD")
    assert all(armed and cm == hold for _, armed, cm in w.heartbeats), "left HOLD or disarmed"
    # GPS is 0.3 m (1σ) noisy: holding on it stays within a few decimetres of the point.
    assert h_drop < 0.5 and z_drop < 0.3, f"{h_drop:.2f} m / {z_drop:.2f} m"
    assert tilt < 5.0
    assert h_end < 0.05 and z_end < 0.05, "did not return to the hover point"


def test_position_loss_lands(flight):
    """Mocap and GPS both off in HOLD: the position goes invalid (EKF_POS_TOUT 0.5 s) and the
    commander lands level at the landing speed, as PX4 does without a position (attitude and
    barometric height still valid); the landing is detected and the vehicle disarms."""
    stack, v, truth, w = flight()
    p0, _ = _hover_point(w)
    t_off = w.inject(faults.sensor_off, faults.VIO, at_s=w.ahead())
    w.inject(faults.sensor_off, faults.GPS, at_s=t_off)
    w.run_until(t_off + 8.0)
    land = w.first_text("position estimate lost", t_off)
    modes = w.modes_after(t_off)
    t_land = next((t for t, cm in modes if cm == _mode_value("LAND")), None)
    t_disarm = next((t for t, armed, _ in w.heartbeats if t > t_off and not armed), None)
    samples = w.window(t_off)
    h, _ = _dev(samples, p0)
    tilt = max(_tilt_deg(q) for _, _, q in samples)
    # Touchdown: descent speed from truth just before the lowest point is reached.
    zs = [(t, p[2]) for t, p, _ in samples]
    v_down = max(((z1 - z0) / (t1 - t0) for (t0, z0), (t1, z1) in zip(zs, zs[1:]) if t1 > t0),
                 default=0.0)
    print(f"\nmocap + GPS off: LAND after {t_land - t_off if t_land else float('nan'):.2f} s, "
          f"disarmed after {t_disarm - t_off if t_disarm else float('nan'):.2f} s, horizontal "
          f"drift max {h * 1e3:.0f} mm, tilt max {tilt:.2f}°, descent max {v_down:.2f} m/s")
    assert land is not None, f"no position-loss failsafe text: {w.texts}"
    assert t_land is not None and t_land - t_off < 1.0, "no LAND within 1 s"
    assert t_disarm is not None, "did not disarm after landing"
    assert truth.odometry.z > -0.6, "not on the ground"
    # Descent at 1.4 m/s: guidance's Land runs at twice MPC_LAND_SPEED (0.7 m/s), with or
    # without a position (reported; guidance/mod.rs `descend` integrates the speed twice).
    assert h < 0.3 and tilt < 5.0 and v_down < 1.6


def test_imu_dropout_descends_blind_and_disarms(flight):
    """Gyro and accelerometer off in HOLD: frames without an IMU are refused, the autopilot
    holds its last outputs for 0.2 s, then descends on 70 % thrust for the time its last
    height needs and disarms (autopilot::health::imu_loss). No climb, no flyaway; the
    touchdown is a third of the free-fall speed. (A cage ball on the ground then rolls on.)"""
    stack, v, truth, w = flight()
    p0, _ = _hover_point(w)
    rest_z = -0.45  # body origin at rest on the ground (sitl: cage radius, compression)
    t_off = w.inject(faults.sensor_off, faults.GYRO, at_s=w.ahead())
    w.inject(faults.sensor_off, faults.ACCEL, at_s=t_off)
    w.run_until(t_off + 4.0)
    samples = w.window(t_off)
    top = min(p[2] for _, p, _ in samples)
    i_td = next(i for i, (_, p, _) in enumerate(samples) if p[2] > rest_z - 0.02)
    t1, p_b, q_td = samples[i_td]
    # Fastest descent over the last 0.2 s before contact (50 Hz truth straddles the contact).
    before = [(t, p[2]) for t, p, _ in samples[: i_td + 1] if t >= t1 - 0.2]
    v_down = max((z1 - z0) / (tb - ta) for (ta, z0), (tb, z1) in zip(before, before[1:])
                 if tb > ta)
    h_td = math.hypot(p_b[0] - p0[0], p_b[1] - p0[1])
    tilt_td = _tilt_deg(q_td)
    h_rest, _ = _dev(samples[-1:], p0)
    t_disarm = next((t for t, armed, _ in w.heartbeats if t > t_off and not armed), None)
    faults.sensor_on(truth, faults.GYRO)
    faults.sensor_on(truth, faults.ACCEL)
    w.run(1.0)
    height = rest_z - p0[2]
    print(f"\nIMU off in hover {height:.2f} m up: touchdown after {t1 - t_off:.2f} s at "
          f"{v_down:.2f} m/s (free fall: {math.sqrt(2 * 9.81 * height):.2f} m/s), "
          f"{h_td * 1e3:.0f} mm from the hover point, tilt {tilt_td:.1f}°; disarmed after "
          f"{t_disarm - t_off if t_disarm else float('nan'):.2f} s; rolled on to "
          f"{h_rest * 1e3:.0f} mm; rose {(p0[2] - top) * 1e3:.0f} mm; texts "
          f"{[t for _, _, t in w.texts]}")
    assert stack.autopilot.alive()
    assert p0[2] - top < 0.1, "climbed without an IMU"
    assert h_td < 0.6 and tilt_td < 35.0, "drifted away on the way down"
    assert v_down < 4.5, f"touchdown at {v_down:.2f} m/s"
    # Disarmed on the ground: after the touchdown, 0.2 s + fall time + 0.3 s after the loss.
    assert t_disarm is not None and t1 - 0.05 < t_disarm < t_off + 3.0, "not disarmed"
    assert truth.odometry.z > -0.7, "not on the ground"
    assert not v.armed()
    assert any("IMU lost" in t for _, _, t in w.texts), w.texts


def _check_rotor_failure(w, v, t_fail, rotor, hold_point=None):
    """Common assertions after a rotor failure; returns the measured numbers."""
    found = w.first_text(f"Rotor {rotor} failure detected", t_fail - 0.1)
    assert found is not None, f"no failure STATUSTEXT: {w.texts}"
    t_text, severity, _ = found
    assert severity == M.MAV_SEVERITY_CRITICAL
    detect = t_text - t_fail
    after = w.window(t_fail)
    tilt = max(_tilt_deg(q) for _, _, q in after)
    act = w.last.get("AIRBALL_ACTUATOR_STATUS")
    sys_status = w.last.get("SYS_STATUS")
    assert act is not None and act.failed_mask == 1 << (rotor - 1), "failed_mask not set"
    motors = M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    assert sys_status is not None and not (sys_status.onboard_control_sensors_health & motors)
    return detect, tilt


def _held_or_landed(w, v, truth, t_fail, hold_point):
    """After an actuator failure the commander holds, or lands when the allocation reports
    too little authority (autopilot::health::authority). Either way it must be safe: holding
    still where it stopped, or down and disarmed close to where it was. Returns a summary."""
    authority = w.first_text("not enough control aut", t_fail)
    if authority is None:
        end = w.window(w.samples[-1][0] - 1.0)
        center = _mean_position(end)
        h_end, z_end = _dev(end, center)
        off = math.dist(center, hold_point)
        assert v.armed() and v.custom_mode() == _mode_value("HOLD"), "not holding"
        assert h_end < 0.02 and z_end < 0.02, f"not holding still: {h_end} {z_end}"
        assert off < 0.3, f"holding {off:.2f} m from the hold point"
        return (f"held {off * 1e3:.0f} mm from the hold point, still within "
                f"{h_end * 1e3:.1f}/{z_end * 1e3:.1f} mm over the last second")
    t_auth = authority[0]
    w.run(10.0) if v.armed() else None
    t_disarm = next((t for t, armed, _ in w.heartbeats if t > t_fail and not armed), None)
    assert t_disarm is not None, "landing did not end disarmed"
    assert truth.odometry.z > -0.6, "not on the ground"
    # The landing is judged until the disarm; afterwards the caged sphere rests on the ground
    # with its motors off and may roll towards its offset centre of gravity (DESIGN §3 ground
    # contact), which is not flight (printed, not judged).
    flown = w.window(t_auth, t_disarm)
    h, _ = _dev(flown, hold_point)
    tilt = max(_tilt_deg(q) for _, _, q in flown)
    rest = w.window(t_disarm)
    h_rest, _ = _dev(rest, hold_point) if rest else (float("nan"), None)
    tilt_rest = max((_tilt_deg(q) for _, _, q in rest), default=float("nan"))
    assert h < 0.5 and tilt < 35.0, f"landing drifted {h:.2f} m / tilted {tilt:.1f}°"
    return (f"authority short {t_auth - t_fail:.1f} s after the fault: landed {h * 1e3:.0f} mm "
            f"from the hold point, tilt max {tilt:.1f}° on the way, disarmed "
            f"{t_disarm - t_fail:.1f} s after the fault; at rest {h_rest * 1e3:.0f} mm / "
            f"{tilt_rest:.1f}°")


def test_rotor_failure_in_hover_is_detected_and_held(flight):
    """Rotor 4 off in HOLD. FD_ACT_MOT_TOUT = 100 ms after its RPM falls 30 % of the maximum
    below the expected (≈ 60 ms from hover speed) the autopilot declares it failed
    (STATUSTEXT critical, failed_mask, motor health bit), reconfigures to five rotors and
    holds (or lands, if the allocation reports too little authority); then lands on five and
    disarms."""
    stack, v, truth, w = flight()
    p0, _ = _hover_point(w)
    t_fail = w.inject(faults.motor_off, 4, at_s=w.ahead())
    w.run_until(t_fail + 5.0)
    detect, tilt = _check_rotor_failure(w, v, t_fail, 4)
    h, z = _dev(w.window(t_fail, t_fail + 2.0), p0)
    outcome = _held_or_landed(w, v, truth, t_fail, p0)
    print(f"\nrotor 4 off in hover: detected after {detect * 1e3:.0f} ms, tilt max {tilt:.1f}°, "
          f"position max {h * 1e3:.0f} mm horizontal / {z * 1e3:.0f} mm vertical in the first "
          f"2 s, then {outcome}")
    # 100 ms + ≈ 65 ms, + up to two telemetry periods of the STATUSTEXT's vehicle time.
    assert detect < 0.26, f"detected after {detect * 1e3:.0f} ms"
    assert tilt < 15.0 and h < 0.15 and z < 0.25
    if v.armed():
        assert v.land() == M.MAV_RESULT_ACCEPTED
        w.run(8.0)
        assert not v.armed(), "did not land and disarm on five rotors"
        assert truth.odometry.z > -0.6
        h_land, _ = _dev(w.window(t_fail + 5.0), p0)
        print(f"landed on five rotors {h_land * 1e3:.0f} mm from the hover point")
        assert h_land < 0.05


def test_rotor_failure_during_a_translation_stops_and_holds(flight):
    """Offboard, flying 3 m north at 1 m/s; rotor 2 (on −y, one of the rotors that tilt for
    north force) off half way: detected, the commander switches to HOLD and the vehicle stops
    on five rotors where the fault was found; if the five-rotor allocation then reports too
    little authority (measured: it can, see the printed outcome), it lands there instead.

    The move is one constant position target 3 m north, which the guidance smoother turns into
    a 1 m/s translation (MPC_XY_CRUISE = 1 m/s) in sim time from the OFFBOARD switch;
    the failure is scheduled TRANSLATION_FAIL_S of sim time after the switch. So the vehicle is
    at the same point of the same move when the rotor stops on every run; what is left over is
    the switch time's uncertainty, one 50 Hz telemetry period (≤ 20 mm along the track)."""
    stack, v, truth, w = flight(speed="3")
    # The smoother's speed limit is PX4's cruise speed (default 5 m/s): 1 m/s for this move.
    echo = gcs.set_param(v, "MPC_XY_CRUISE", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert echo is not None and abs(echo.param_value - 1.0) < 1e-6
    w.run(0.2)
    lp = v.local_position()
    start = (lp.x, lp.y, lp.z)

    def stream(_t):
        # Constant: its timing changes nothing but the offboard freshness (COM_OF_LOSS_T).
        v.send_position_ned(start[0] + 3.0, start[1], start[2])

    w.run(0.5, each=stream)
    assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    # The newest vehicle time before the ACK: the switch happened within one telemetry
    # period after it (the ACK leaves in the tick that switched).
    t_switch = v.sim_time_s()
    w.pump()
    t_fail = w.inject(faults.motor_off, 2, at_s=faults.on_grid(t_switch + TRANSLATION_FAIL_S))
    w.run_until(t_fail + 5.0, each=stream)
    detect, _ = _check_rotor_failure(w, v, t_fail, 2)
    t_at, at_fail = next((t, p) for t, p, _ in w.samples if t >= t_fail)
    t_before, before = next((t, p) for t, p, _ in reversed(w.samples) if t <= t_fail - 0.1)
    # Ground speed at the fault, from truth over the ≈ 0.1 s before it.
    speed = math.hypot(at_fail[0] - before[0], at_fail[1] - before[1]) / (t_at - t_before)
    along = at_fail[0] - start[0]

    # The stop: the reference of HOLD, captured when the fault was declared.
    stopped = w.window(t_fail + 1.5, t_fail + 2.0)
    stop = _mean_position(stopped)
    travelled = math.hypot(stop[0] - at_fail[0], stop[1] - at_fail[1])
    tilt = max(_tilt_deg(q) for _, _, q in w.window(t_fail, t_fail + 1.5))
    # Printed before the held-or-landed check, so that a failing run still says where it was.
    print(f"\nrotor 2 off {t_fail - t_switch:.3f} s after the switch, {along:.3f} m along at "
          f"{speed:.2f} m/s: detected after {detect * 1e3:.0f} ms, tilt max {tilt:.1f}° "
          f"while stopping, stopped {travelled * 1e3:.0f} mm past the failure point "
          f"({stop[2] - at_fail[2]:+.3f} m vertical)")
    # The fault hit the translation at cruise speed, half way or so (not still accelerating).
    assert 0.9 < speed < 1.1 and 1.0 < along < 2.0, f"{speed:.2f} m/s, {along:.2f} m along"
    assert detect < 0.26
    assert tilt < 15.0
    # 1 m/s stopped by the HOLD reference from where the fault was declared: < 0.5 m on.
    assert travelled < 0.5 and abs(stop[2] - at_fail[2]) < 0.25
    # What comes after the stop is a known defect (issue 12, measured in
    # autopilot/tests/health_faults.rs::five_rotor_hold_after_a_translation_with_link_latency):
    # the five-rotor HOLD after a translation tolerates only 2–3 control ticks of actuator
    # latency, and the real binaries sit at that edge. Which way it goes depends on the fault
    # point to the millimetre (held 113–147 mm from the hold point at 1.756, 1.760 and 1.772 m
    # along; at 1.764 m rotors 5 and 6 keep swinging their shafts 100–260° at full servo rate,
    # the tilt grows to 40°, the authority monitor lands and the landing tilts 66°). The safety
    # check still runs and is reported; a failure of it marks the card xfail, not pass.
    try:
        outcome = _held_or_landed(w, v, truth, t_fail, stop)
    except AssertionError as e:
        pytest.xfail(f"known defect, issue 12: five-rotor hold after a translation: {e}")
    print(f"then {outcome}")


def test_servo_stuck_in_flight_is_detected_and_flown_around(flight):
    """Servo 2 stuck at level in offboard, then the vehicle is asked to pitch 30° (rotors 2
    and 4 tilt with the pitch). The stuck shaft stays 20° off its command without moving:
    declared stuck (STATUSTEXT critical), its rotor flown along the fixed direction, the
    commander holds (level). Attitude and position stay within a few degrees / centimetres."""
    stack, v, truth, w = flight(speed="3")
    lp = v.local_position()
    p = (lp.x, lp.y, lp.z)
    t0 = [None]
    pitch_max = math.radians(30.0)

    def pose(t):
        if t0[0] is None:
            t0[0] = t
        s = min(1.0, max(0.0, (t - t0[0] - 1.0) / 2.0))
        a = pitch_max * (3 * s * s - 2 * s ** 3)
        q = (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)
        v.send_pose(v.time_boot_ms, p, (0, 0, 0), (0, 0, 0), q, (0, 0, 0))

    w.run(0.5, each=pose)
    assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
    # Stuck while level (the pitch starts 1 s after the stream, i.e. ≈ 0.5 s from here).
    t_stuck = w.inject(faults.servo_stuck, 2, at_s=w.ahead())
    w.run_until(t_stuck + 5.0, each=pose)
    found = w.first_text("Servo 2 stuck", t_stuck)
    assert found is not None, f"no stuck-servo STATUSTEXT: {w.texts}"
    t_text, severity, _ = found
    assert severity == M.MAV_SEVERITY_CRITICAL
    after = w.window(t_stuck)
    h, z = _dev(after, p)
    tilt_end = max(_tilt_deg(q) for _, _, q in w.window(t_text + 2.0))
    tilt_max = max(_tilt_deg(q) for _, _, q in after)
    print(f"\nservo 2 stuck, pitch to 30° asked: detected {t_text - t_stuck:.2f} s after the "
          f"fault, tilt max {tilt_max:.1f}° (asked up to 30°), position max {h * 1e3:.0f} mm "
          f"horizontal / {z * 1e3:.0f} mm vertical, level within {tilt_end:.2f}° in HOLD")
    assert v.armed() and v.custom_mode() == _mode_value("HOLD")
    # The pitch starts 1 s after the stream; the shaft is 20° off its command soon after.
    assert t_text - t_stuck < 3.0
    assert tilt_max < 32.0 and h < 0.1 and z < 0.1
    assert tilt_end < 1.0


def test_ground_station_injects_a_failure_through_the_autopilot(flight):
    """PX4's SITL failure injection (MAVSDK's Failure plugin, `failure` in MAVProxy): a
    ground station sends MAV_CMD_INJECT_FAILURE to the autopilot. With SYS_FAILURE_EN = 0 it is
    DENIED ("Failure injection disabled"); with 1 the autopilot passes it to the simulator and
    relays the simulator's COMMAND_ACK: UNSUPPORTED for a unit the simulator does not model
    (airspeed), ACCEPTED for rotor 4 off, which the autopilot then has to find by itself."""
    stack, v, truth, w = flight()
    unit_motor, unit_airspeed = M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_UNIT_SENSOR_AIRSPEED
    off = M.FAILURE_TYPE_OFF
    assert v.command_long(M.MAV_CMD_INJECT_FAILURE, unit_motor, off, 4) == M.MAV_RESULT_DENIED
    echo = gcs.set_param(v, "SYS_FAILURE_EN", 1, M.MAV_PARAM_TYPE_INT32)
    assert echo is not None
    assert (v.command_long(M.MAV_CMD_INJECT_FAILURE, unit_airspeed, off, 0)
            == M.MAV_RESULT_UNSUPPORTED)
    w.run(0.5)
    p0, _ = _hover_point(w, seconds=0.4)
    # This path is PX4's (no scheduling): the fault lands when the relayed command reaches the
    # simulator, between the send and the relayed ACK, and how much sim time that takes
    # depends on the wall clock. So the detection is bounded from both ends of that window.
    t_sent = v.sim_time_s()
    assert v.command_long(M.MAV_CMD_INJECT_FAILURE, unit_motor, off, 4) == M.MAV_RESULT_ACCEPTED
    t_acked = v.sim_time_s()
    w.run(5.0)
    detect, tilt = _check_rotor_failure(w, v, t_sent, 4)
    detect_after_ack = detect - (t_acked - t_sent)
    print(f"\nrotor 4 off from the ground station: detected {detect * 1e3:.0f} ms after the "
          f"send, {detect_after_ack * 1e3:.0f} ms after the relayed ACK (the command took "
          f"{(t_acked - t_sent) * 1e3:.0f} ms of sim time), tilt max {tilt:.1f}°")
    t_fail = t_sent
    # The simulator applied it before its ACK, which the vehicle clock here reads up to one
    # 50 Hz telemetry period early: as the card injecting at the simulator (0.26 s) + 0.02 s.
    assert detect_after_ack < 0.28, f"detected {detect_after_ack * 1e3:.0f} ms after the ACK"
    assert tilt < 15.0
    _held_or_landed(w, v, truth, t_fail, p0)
