"""Fault injection into `airball-sitl`: PX4's MAV_CMD_INJECT_FAILURE on the ground-truth socket.

The simulator reads COMMAND_LONGs on the socket it streams ground truth from (UDP, to
19410+instance) and answers COMMAND_ACK to the sender; it obeys MAV_CMD_INJECT_FAILURE only when
started with `--allow-failure-injection` (harness.processes passes it) and only from loopback,
and answers DENIED otherwise; pymavlink's `udpin` connection replies to
the last sender by itself, so the `Truth` listener of harness.vehicle is all a test needs. The
autopilot is never told: it has to notice from what it measures (sitl/src/faults.rs).

Units and types are common.xml's FAILURE_UNIT / FAILURE_TYPE; the instance is 0 (all) or the
rotor / servo number 1..6.

Scheduled faults (Air-Ball extension on this test-only socket, sitl/src/faults.rs): param4 =
the sim time [s] at which the simulator applies the change, exactly at the first physics step
starting at or after it; the COMMAND_ACK comes at once (ACCEPTED = scheduled,
TEMPORARILY_REJECTED = that time had already passed). A fault put at a sim time lands at the
same point of the flight on every run, however busy the machine is; `at_s=` on every helper
below does that, `ahead(truth, lead_s)` picks such a time a little after the truth stream's
latest sample. Without `at_s` the fault applies when the simulator reads the command (PX4).
"""
import math
import time

from pymavlink import mavutil

M = mavutil.mavlink

MAV_CMD_INJECT_FAILURE = 420

# FAILURE_UNIT (common.xml)
GYRO = 0
ACCEL = 1
MAG = 2
BARO = 3
GPS = 4
VIO = 6  # the motion-capture system
MOTOR = 101
SERVO = 102

# FAILURE_TYPE (common.xml)
OK = 0
OFF = 1
STUCK = 2

#: The simulator's MAVLink address (sysid 1, compid 200).
SIM_SYSTEM, SIM_COMPONENT = 1, 200


#: Scheduled times are put on this grid [s]: multiples of 1/1024 s (≈ 1 ms, a physics step or
#: four) are exact in param4's f32 up to 2^14 s of sim time.
GRID_S = 1.0 / 1024.0


def on_grid(t_s):
    """The first time on the f32-exact grid at or after `t_s` [s]."""
    return math.ceil(t_s / GRID_S - 1e-9) * GRID_S


def ahead(truth, lead_s):
    """A sim time [s] `lead_s` after the truth stream's latest sample, on the grid: far enough
    ahead that the command arrives first (the lead is sim time; the command needs a few
    milliseconds of wall time), close enough not to slow the card."""
    truth.wait()
    return on_grid(truth.odometry.time_usec * 1e-6 + lead_s)


def inject(truth, unit, kind, instance=0, timeout=5.0, at_s=None, on_sample=None):
    """Send MAV_CMD_INJECT_FAILURE(unit, kind, instance) to the simulator; wait for its ACK.

    Returns (result, sim_time_s): the COMMAND_ACK result and when the fault takes effect:
    `at_s` if given (scheduled; it should be on the grid, see `on_grid`), else the simulator
    time of the last ground-truth sample before the ACK (the simulator reads commands right
    after sending a truth sample). Truth samples read meanwhile update `truth` and are passed
    to `on_sample(m)` if given (so a recorder misses none).
    """
    truth.wait()  # the socket learns the simulator's address from the first datagram
    conn = truth.conn
    if at_s is not None and not (at_s > 0 and math.isfinite(at_s)):
        raise ValueError(f"scheduled time must be a positive sim time, not {at_s}")
    conn.mav.command_long_send(SIM_SYSTEM, SIM_COMPONENT, MAV_CMD_INJECT_FAILURE, 0,
                               unit, kind, instance, at_s or 0, 0, 0, 0)
    t_us = truth.odometry.time_usec
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None:
            continue
        t = m.get_type()
        if t == "ODOMETRY":
            truth.odometry = m
            t_us = m.time_usec
        elif t == "HIL_STATE_QUATERNION":
            truth.state = m
        elif t == "COMMAND_ACK" and m.command == MAV_CMD_INJECT_FAILURE:
            return m.result, (at_s if at_s is not None else t_us * 1e-6)
        if t in ("ODOMETRY", "HIL_STATE_QUATERNION") and on_sample is not None:
            on_sample(m)
    raise TimeoutError(f"no COMMAND_ACK for INJECT_FAILURE({unit}, {kind}, {instance})")


def sensor_off(truth, unit, **kw):
    """Drop a sensor (GYRO, ACCEL, MAG, BARO, GPS, VIO); returns the sim time [s] it takes
    effect. Keywords as `inject` (`at_s=` schedules it)."""
    return _accepted(inject(truth, unit, OFF, **kw))


def sensor_on(truth, unit, **kw):
    """Restore a sensor; returns the sim time [s]."""
    return _accepted(inject(truth, unit, OK, **kw))


def motor_off(truth, rotor, **kw):
    """Fail rotor `rotor` (1..6): it ignores its command and spins down."""
    return _accepted(inject(truth, MOTOR, OFF, rotor, **kw))


def servo_stuck(truth, rotor, **kw):
    """Stick rotor `rotor`'s servo (1..6) where its shaft is when the fault lands."""
    return _accepted(inject(truth, SERVO, STUCK, rotor, **kw))


def _accepted(ack):
    result, t = ack
    if result != M.MAV_RESULT_ACCEPTED:
        hint = {M.MAV_RESULT_DENIED: " (DENIED: was airball-sitl started with "
                                     "--allow-failure-injection?)",
                M.MAV_RESULT_TEMPORARILY_REJECTED: " (the scheduled sim time had passed when "
                                                   "the command arrived: schedule further "
                                                   "ahead)"}.get(result, "")
        raise AssertionError(f"INJECT_FAILURE refused: result {result}{hint}")
    return t
