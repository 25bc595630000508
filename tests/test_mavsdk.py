"""Flight card: MAVSDK. The MAVSDK 4 native Python binding flies the vehicle as it flies PX4 SITL.

connect (`udpin://` on the API link) → identity and version → parameters (read, full list,
set through `set_takeoff_altitude`) → arm → take off → offboard position setpoint → land →
auto-disarm. MAVSDK runs on its own threads with wall-clock timeouts (0.5 s command retries,
3 s heartbeat timeout), so the stack runs at the fixture's modest speed-up; all waits here are
measured in vehicle time from the simulator's ground truth (ODOMETRY.time_usec).

Tolerances (ground truth): take-off height ±0.10 m of MIS_TAKEOFF_ALT above the arming point
(PX4's own take-off acceptance is 0.3 m; the hover here settles within a few cm); offboard
target reached within 0.10 m and held for 1 s (DESIGN §8 floor is 5 cm; 0.10 m leaves room for
the position controller's approach without ever confusing "arrived" with "on the way");
landed within 0.10 m of the arming height.
"""
import math
import time

import pytest
# mavsdk 4.x: the native binding (no mavsdk_server); tests/requirements.txt pins it. A missing
# package is a collection error on purpose, not a skip that would hide an untested client.
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.autopilot import Autopilot
from mavsdk.plugins.action import Action
from mavsdk.plugins.info import Info
from mavsdk.plugins.offboard import Offboard, PositionNedYaw
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry

from harness import gcs

TAKEOFF_M = 3.0            # set through MAVSDK (default MIS_TAKEOFF_ALT is 2.5)
OFFBOARD_DELTA_NE = (1.0, -0.5)
POS_TOL_M = 0.10


def _now(truth):
    truth.pump()
    return gcs.truth_time_s(truth)


def _wait(truth, pred, sim_s, what):
    """Poll `pred()` until true; fail after `sim_s` of vehicle time. Returns the time taken."""
    t0 = _now(truth)
    deadline = time.monotonic() + sim_s * 2 + 30
    while True:
        if pred():
            return _now(truth) - t0
        assert _now(truth) - t0 < sim_s and time.monotonic() < deadline, \
            f"{what}: not within {sim_s} s of vehicle time"
        time.sleep(0.02)


def _held(truth, pred, hold_s, sim_s, what):
    """`pred()` continuously true for `hold_s` of vehicle time, within `sim_s`."""
    since = [None]

    def ok():
        now = _now(truth)
        if not pred():
            since[0] = None
            return False
        if since[0] is None:
            since[0] = now
        return now - since[0] >= hold_s
    return _wait(truth, ok, sim_s, what)


@pytest.fixture
def drone(stack):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    sdk = Mavsdk(cfg)
    # The API link's remote port; 127.0.0.1 so that nothing but loopback traffic is heard.
    sdk.add_any_connection(f"udpin://127.0.0.1:{stack.ports.api_remote}")
    system = sdk.first_autopilot(20.0)
    assert system is not None, "MAVSDK found no autopilot (HEARTBEAT from compid 1)"
    yield system
    sdk.destroy()


def test_mavsdk_flight_card(stack, drone, truth):
    truth.wait()
    # -- identity ------------------------------------------------------------------------------
    assert drone.autopilot_type() == Autopilot.PX4, "MAVSDK would not use its PX4 behaviour"
    assert drone.is_connected()
    info = Info(drone)
    version = _retry(info.get_version)          # from AUTOPILOT_VERSION
    assert version.flight_sw_major >= 1

    # -- parameters ----------------------------------------------------------------------------
    param, action, tel, offboard = Param(drone), Action(drone), Telemetry(drone), Offboard(drone)
    assert math.isclose(param.get_param_float("MIS_TAKEOFF_ALT"), 2.5, rel_tol=1e-6)
    assert param.get_param_int("SYS_AUTOSTART") == 52000    # bytewise INT32, decoded by MAVSDK
    everything = param.get_all_params()
    names = {p.name for p in everything.int_params} | {p.name for p in everything.float_params}
    assert len(names) > 20 and {"COM_OF_LOSS_T", "MPC_XY_CRUISE", "CA_FAILED_MASK"} <= names
    action.set_takeoff_altitude(TAKEOFF_M)      # PARAM_SET MIS_TAKEOFF_ALT, echo awaited
    assert math.isclose(param.get_param_float("MIS_TAKEOFF_ALT"), TAKEOFF_M, rel_tol=1e-6)

    # -- arm, take off -------------------------------------------------------------------------
    _wait(truth, lambda: tel.health().is_local_position_ok, 10, "local position ok")
    ground = gcs.altitude_up(truth)
    action.arm()                                 # raises ActionError unless ACCEPTED
    _wait(truth, tel.armed, 2, "armed in HEARTBEAT")
    action.takeoff()
    target_up = ground + TAKEOFF_M
    _wait(truth, tel.in_air, 5, "in air (EXTENDED_SYS_STATE)")
    _held(truth, lambda: abs(gcs.altitude_up(truth) - target_up) < POS_TOL_M
          and tel.flight_mode() == FlightMode.HOLD, 1.0, 15, "take-off to MIS_TAKEOFF_ALT")

    # -- offboard position setpoint ------------------------------------------------------------
    n0, e0, d0 = gcs.truth_position(truth)
    yaw_deg = 0.0
    offboard.set_position_ned(PositionNedYaw(n0, e0, d0, yaw_deg))   # stream first (PX4 rule)
    offboard.start()                              # DO_SET_MODE OFFBOARD; raises if denied
    _wait(truth, lambda: tel.flight_mode() == FlightMode.OFFBOARD, 3, "OFFBOARD in HEARTBEAT")
    goal = (n0 + OFFBOARD_DELTA_NE[0], e0 + OFFBOARD_DELTA_NE[1], d0)
    offboard.set_position_ned(PositionNedYaw(*goal, yaw_deg))
    _held(truth, lambda: math.dist(truth.position(), goal) < POS_TOL_M, 1.0, 15,
          "offboard position setpoint")
    # MAVSDK's own view agrees with ground truth (LOCAL_POSITION_NED is in the truth frame).
    pos = tel.position_velocity_ned().position
    assert math.dist((pos.north_m, pos.east_m, pos.down_m), gcs.truth_position(truth)) < 0.05
    offboard.stop()                               # PX4: back to HOLD
    _wait(truth, lambda: tel.flight_mode() == FlightMode.HOLD, 3, "HOLD after offboard stop")

    # -- land, auto-disarm ---------------------------------------------------------------------
    action.land()
    _wait(truth, lambda: tel.flight_mode() == FlightMode.LAND, 3, "LAND mode")
    # 3 m at MPC_LAND_SPEED 0.7 m/s ≈ 4.3 s, + COM_DISARM_LAND 2 s: 20 s is generous.
    _wait(truth, lambda: not tel.armed(), 20, "auto-disarm after landing")
    assert tel.landed_state() == LandedState.ON_GROUND
    assert abs(gcs.altitude_up(truth) - ground) < POS_TOL_M, "not on the ground"
    n, e, _ = gcs.truth_position(truth)
    assert math.dist((n, e), goal[:2]) < 0.3, "drifted while landing"
    assert stack.autopilot.alive()


def _retry(fn, tries=20, pause_s=0.1):
    """MAVSDK's Info plugin answers INFORMATION_NOT_RECEIVED_YET until AUTOPILOT_VERSION is in."""
    for i in range(tries):
        try:
            return fn()
        except Exception:
            if i == tries - 1:
                raise
            time.sleep(pause_s)
