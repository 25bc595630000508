"""Flight card: commands. Arm and disarm acknowledged and visible; unknown commands UNSUPPORTED.

The command protocol clients rely on (mavlink_compat.md §4, clients.md §3c): one COMMAND_ACK per
COMMAND_LONG / COMMAND_INT, from the autopilot (1+i / 1), addressed to the sender, for the same
command id, within MAVSDK's 0.5 s retry timeout; arming state shown in the next HEARTBEAT; a
command the vehicle does not implement answered MAV_RESULT_UNSUPPORTED (QGC waits 3 × 3 s for
an unanswered one), including ids absent from the autopilot's own dialect.
"""
import time

import pytest

from pymavlink import mavutil

from harness import gcs

M = mavutil.mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def _ack_for(v, command, timeout=3.0):
    """The COMMAND_ACK for `command`, reading everything so the vehicle clock stays current."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv(timeout=deadline - time.monotonic())
        if m is not None and m.get_type() == "COMMAND_ACK" and m.command == command:
            return m
    return None


def test_arm_disarm_acknowledged(stack, vehicle, truth):
    sysid = 1 + stack.ports.instance
    assert not vehicle.armed()

    vehicle.wait_sim(0.5)
    # Send time on the simulator's clock (our telemetry clock may trail by its backlog).
    t0 = gcs.fresh_truth(truth).time_usec * 1e-6
    vehicle.mav.command_long_send(sysid, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = _ack_for(vehicle, ARM)
    assert ack is not None, "no COMMAND_ACK for arm"
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (sysid, 1)
    assert (ack.target_system, ack.target_component) == (255, 190), "ACK not addressed to us"
    # How soon in vehicle time: the ACK leaves in the poll that handles the command
    # (autopilot/tests/link_commands.rs checks that on a fake clock); measured from here it
    # also holds this process's own delays × the speed factor, so it is printed, not judged.
    assert t0 > 0
    print(f"\nACK seen {vehicle.sim_time_s() - t0:.3f} s of vehicle time after the send")
    assert vehicle.wait_armed(True, timeout=5), "HEARTBEAT does not show SAFETY_ARMED"

    # MAVSDK's retry (same command, confirmation 1): acknowledged again, no state change.
    vehicle.mav.command_long_send(sysid, 1, ARM, 1, 1, 0, 0, 0, 0, 0, 0)
    ack = _ack_for(vehicle, ARM)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED

    # pymavlink's default addressing (target component 0) reaches the autopilot too.
    vehicle.mav.command_long_send(sysid, 0, ARM, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = _ack_for(vehicle, ARM)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, "disarm not accepted"
    assert vehicle.wait_armed(False, timeout=5), "HEARTBEAT still shows SAFETY_ARMED"

    # Disarming a disarmed vehicle is not an error (PX4 ACCEPTED); param1 not 0/1 is DENIED.
    assert vehicle.disarm() == M.MAV_RESULT_ACCEPTED
    assert vehicle.command_long(ARM, 0.5) == M.MAV_RESULT_DENIED
    assert not vehicle.armed()


def test_auto_disarm_without_takeoff(stack, vehicle):
    """COM_DISARM_PRFLT (10 s): armed on the ground without a take-off → disarmed by itself."""
    vehicle.wait_sim(0.5)  # learn the vehicle clock first
    assert vehicle.arm() == M.MAV_RESULT_ACCEPTED
    t0 = gcs.wait_heartbeat_state(vehicle, gcs.armed_flag, timeout=5)
    assert t0 is not None, "no armed HEARTBEAT"
    t1 = gcs.wait_heartbeat_state(vehicle, lambda hb: not gcs.armed_flag(hb), timeout=30)
    assert t1 is not None, "still armed"
    dt = t1 - t0
    # 10 s nominal. Both changes are announced by an immediate HEARTBEAT, and our clock is the
    # time_boot_ms of the telemetry just before it (≤ 10 ms apart at 100 Hz ATTITUDE): ±0.2 s.
    assert abs(dt - 10.0) <= 0.2, f"auto-disarm after {dt:.1f} s of vehicle time"


def test_unknown_commands_answered_unsupported(stack, vehicle):
    sysid = 1 + stack.ports.instance
    cases = [
        # (how, command): in common.xml but not implemented by this vehicle ...
        ("long", M.MAV_CMD_DO_SET_SERVO),
        ("long", M.MAV_CMD_DO_PARACHUTE),
        ("int", M.MAV_CMD_DO_SET_ROI_LOCATION),
        # ... and ids no dialect defines: the autopilot must still read the id and answer.
        ("long", 42424),
        ("int", 65000),
    ]
    for how, command in cases:
        vehicle.pump()
        if how == "long":
            vehicle.mav.command_long_send(sysid, 1, command, 0, 1, 2, 3, 4, 5, 6, 7)
        else:
            vehicle.mav.command_int_send(sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command,
                                         0, 0, 1, 2, 3, 4, 280_653_000, -806_236_000, 5.0)
        ack = _ack_for(vehicle, command)
        assert ack is not None, f"COMMAND_{how.upper()} {command} not answered"
        assert ack.result == M.MAV_RESULT_UNSUPPORTED, f"{command}: result {ack.result}"
        assert (ack.target_system, ack.target_component) == (255, 190)

    # REQUEST_MESSAGE for a message this vehicle does not produce (QGC asks for
    # AVAILABLE_MODES 435 and COMPONENT_METADATA 397 at connect): answered, not ignored.
    for msg_id in (435, 397):
        vehicle.pump()
        vehicle.mav.command_long_send(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                      msg_id, 0, 0, 0, 0, 0, 0)
        ack = _ack_for(vehicle, M.MAV_CMD_REQUEST_MESSAGE)
        assert ack is not None, f"REQUEST_MESSAGE({msg_id}) not answered"
        assert ack.result == M.MAV_RESULT_UNSUPPORTED, f"REQUEST_MESSAGE({msg_id}): {ack.result}"

    # Commands addressed to another system are not ours to answer.
    vehicle.pump()
    vehicle.mav.command_long_send(sysid + 100, 1, M.MAV_CMD_DO_SET_SERVO, 0, 0, 0, 0, 0, 0, 0, 0)
    assert _ack_for(vehicle, M.MAV_CMD_DO_SET_SERVO, timeout=1.0) is None
    assert stack.autopilot.alive()


def _home_after_arming(v, timeout=10.0):
    """The first HOME_POSITION sent after the vehicle reports armed."""
    deadline = time.monotonic() + timeout
    armed = False
    while time.monotonic() < deadline:
        m = v.recv(["HEARTBEAT", "HOME_POSITION"], timeout=1.0)
        if m is None:
            continue
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
            armed = gcs.armed_flag(m)
        elif m.get_type() == "HOME_POSITION" and armed:
            return m
    return None


def test_home_position_is_the_arming_point(stack, vehicle, truth):
    truth.wait()
    vehicle.wait_sim(0.5)
    ground_up = gcs.altitude_up(truth)
    assert ground_up > 0.2, "test premise: the vehicle's centre rests above the origin plane"
    assert vehicle.arm() == M.MAV_RESULT_ACCEPTED
    home = _home_after_arming(vehicle)
    assert home is not None, "no HOME_POSITION after arming"
    origin_amsl = gcs.read_param(vehicle, "HOME_ALT").param_value
    vehicle.disarm()
    # 0.05 m: estimator vs truth at rest is ~1 cm (MAVSDK test); float32 mm altitude is exact.
    assert abs(home.z - (-ground_up)) < 0.05, f"HOME_POSITION.z {home.z:.3f}, arming z {-ground_up:.3f}"
    assert abs(home.altitude / 1000.0 - (origin_amsl + ground_up)) < 0.05, \
        f"HOME_POSITION.altitude {home.altitude / 1000.0:.3f} m, arming point at " \
        f"{origin_amsl + ground_up:.3f} m AMSL"


def test_takeoff_p7_is_an_amsl_altitude(stack, vehicle, truth):
    """What QGC's PX4 plugin and MAVProxy's `takeoff` send: p7 = the wanted altitude AMSL."""
    truth.wait()
    vehicle.wait_sim(0.5)
    assert vehicle.arm() == M.MAV_RESULT_ACCEPTED
    home = _home_after_arming(vehicle)
    assert home is not None
    origin_amsl = gcs.read_param(vehicle, "HOME_ALT").param_value
    want_amsl = home.altitude / 1000.0 + 2.0
    assert vehicle.takeoff(want_amsl) == M.MAV_RESULT_ACCEPTED
    assert vehicle.wait_mode("HOLD", timeout=30)
    vehicle.wait_sim(2.0)
    flown_amsl = origin_amsl + gcs.altitude_up(truth)
    vehicle.land()
    # 0.10 m: the hover settles within a few cm (take-off tests above).
    assert abs(flown_amsl - want_amsl) < 0.10, \
        f"asked for {want_amsl:.2f} m AMSL, hovering at {flown_amsl:.2f} m AMSL"
