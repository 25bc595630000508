"""Fault injection into `airball-sitl`: PX4's MAV_CMD_INJECT_FAILURE on the ground-truth socket.

The simulator reads COMMAND_LONGs on the socket it streams ground truth from (UDP, to
19410+instance) and answers COMMAND_ACK to the sender; it obeys MAV_CMD_INJECT_FAILURE only when
started with `--allow-failure-injection` (harness.processes passes it) and only from loopback,
and answers DENIED otherwise; pymavlink's `udpin` connection replies to
the last sender by itself, so the `Truth` listener of harness.vehicle is all a test needs. The
autopilot is never told: it has to notice from what it measures (sitl/src/faults.rs).

Units and types are common.xml's FAILURE_UNIT / FAILURE_TYPE; the instance is 0 (all) or the
rotor / servo number 1..6.
"""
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


def inject(truth, unit, kind, instance=0, timeout=5.0):
    """Send MAV_CMD_INJECT_FAILURE(unit, kind, instance) to the simulator; wait for its ACK.

    Returns (result, sim_time_s): the COMMAND_ACK result and the simulator time of the last
    ground-truth sample before the ACK, i.e. when the fault took effect (the simulator reads
    commands right after sending a truth sample). Truth samples read meanwhile update `truth`.
    """
    truth.wait()  # the socket learns the simulator's address from the first datagram
    conn = truth.conn
    conn.mav.command_long_send(SIM_SYSTEM, SIM_COMPONENT, MAV_CMD_INJECT_FAILURE, 0,
                               unit, kind, instance, 0, 0, 0, 0)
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
            return m.result, t_us * 1e-6
    raise TimeoutError(f"no COMMAND_ACK for INJECT_FAILURE({unit}, {kind}, {instance})")


def sensor_off(truth, unit):
    """Drop a sensor (GYRO, ACCEL, MAG, BARO, GPS, VIO); returns the sim time [s]."""
    return _accepted(inject(truth, unit, OFF))


def sensor_on(truth, unit):
    """Restore a sensor; returns the sim time [s]."""
    return _accepted(inject(truth, unit, OK))


def motor_off(truth, rotor):
    """Fail rotor `rotor` (1..6): it ignores its command and spins down."""
    return _accepted(inject(truth, MOTOR, OFF, rotor))


def servo_stuck(truth, rotor):
    """Stick rotor `rotor`'s servo (1..6) where its shaft is now."""
    return _accepted(inject(truth, SERVO, STUCK, rotor))


def _accepted(ack):
    result, t = ack
    if result != M.MAV_RESULT_ACCEPTED:
        hint = (" (DENIED: was airball-sitl started with --allow-failure-injection?)"
                if result == M.MAV_RESULT_DENIED else "")
        raise AssertionError(f"INJECT_FAILURE refused: result {result}{hint}")
    return t
