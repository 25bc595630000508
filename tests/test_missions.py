"""Flight card: missions. Upload, download, compare; fence and rally; clear; a refused upload.

The MAVLink mission protocol as QGC and MAVSDK run it against PX4 (mavlink_compat.md §7):
MISSION_COUNT → MISSION_REQUEST_INT(0..n-1) in order → MISSION_ACK(ACCEPTED); download with
MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT → MISSION_ITEM_INT. PX4 stores
items as sent (seq 0 is the first item, not home), so the round trip is exact: integers
bit for bit, floats as the float32 that went out.
"""
import math

from pymavlink import mavutil

from harness import gcs

M = mavutil.mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
HOME_LAT_E7, HOME_LON_E7 = 280_653_000, -806_236_000
NAN = float("nan")


def _plan():
    """Take off, two waypoints (one with a hold), loiter, change speed, land: a lab pattern
    within 5 m of home (1e-7 deg of latitude ≈ 1.1 cm)."""
    it = gcs.mission_item_int
    return [
        it(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 2.5, (0, 0, 0, NAN)),
        it(1, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_E7 + 180, HOME_LON_E7, 3.0, (1.5, 0.3, 0, NAN)),
        it(2, M.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0.0, (1, 2.0, -1, 0), frame=M.MAV_FRAME_MISSION),
        it(3, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_E7 + 180, HOME_LON_E7 + 200, 3.0, (0, 0.3, 0, 90.0)),
        it(4, M.MAV_CMD_NAV_LOITER_TIME, HOME_LAT_E7, HOME_LON_E7 + 200, 2.0, (2.0, 0, 0, NAN)),
        it(5, M.MAV_CMD_NAV_LAND, HOME_LAT_E7, HOME_LON_E7, 0.0, (0, 0, 0, NAN)),
    ]


def _same_float(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


def _assert_items_equal(sent, got):
    assert len(got) == len(sent)
    for s, g in zip(sent, got):
        where = f"item {s['seq']}"
        assert g.seq == s["seq"], where
        assert g.command == s["command"], where
        assert g.frame == s["frame"], where
        assert (g.x, g.y) == (s["x"], s["y"]), f"{where}: lat/lon {g.x},{g.y}"
        assert g.autocontinue == s["autocontinue"], where
        # Floats travel as float32: compare with the float32 that was sent.
        assert _same_float(g.z, gcs.f32(s["z"])), f"{where}: z {g.z}"
        for k in ("param1", "param2", "param3", "param4"):
            assert _same_float(getattr(g, k), gcs.f32(s[k])), f"{where}: {k} {getattr(g, k)}"
        assert g.mission_type == s["mission_type"], where


def test_mission_upload_download_round_trip(stack, vehicle):
    plan = _plan()
    ack, requested = gcs.upload_mission(vehicle, plan)
    assert ack is not None, f"no MISSION_ACK (requested {requested})"
    assert ack.type == M.MAV_MISSION_ACCEPTED, f"MISSION_ACK {ack.type}"
    # Each item asked for exactly once and in order: nothing lost over loopback.
    assert requested == list(range(len(plan)))
    assert ack.opaque_id != 0, "plan id (opaque_id) not set"

    got = gcs.download_mission(vehicle)
    assert got is not None, "download failed"
    _assert_items_equal(plan, got)

    # MISSION_CURRENT tells a ground station the size of the plan it now runs.
    m = vehicle.recv("MISSION_CURRENT", timeout=10)
    assert m is not None and m.total == len(plan) and m.seq == 0

    # Fence and rally plans live beside the mission and come back separately.
    fence = [gcs.mission_item_int(i, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                  HOME_LAT_E7 + dy, HOME_LON_E7 + dx, 0.0, (4, 0, 0, 0),
                                  frame=M.MAV_FRAME_GLOBAL_INT, mission_type=1)
             for i, (dy, dx) in enumerate([(-900, -900), (-900, 900), (900, 900), (900, -900)])]
    rally = [gcs.mission_item_int(0, M.MAV_CMD_NAV_RALLY_POINT, HOME_LAT_E7 + 450,
                                  HOME_LON_E7 - 450, 5.0, (0, 0, 0, 0), mission_type=2)]
    for mission_type, items in ((1, fence), (2, rally)):
        ack, _ = gcs.upload_mission(vehicle, items, mission_type=mission_type)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED, f"type {mission_type}"
        _assert_items_equal(items, gcs.download_mission(vehicle, mission_type=mission_type))
    # The mission itself is untouched by the fence and rally uploads.
    _assert_items_equal(plan, gcs.download_mission(vehicle))

    # MISSION_CLEAR_ALL of the mission: ACK ACCEPTED, then an empty plan; the fence stays.
    vehicle.pump()
    vehicle.mav.mission_clear_all_send(vehicle.conn.target_system, 1, 0)
    ack = vehicle.recv("MISSION_ACK", timeout=5)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    assert gcs.download_mission(vehicle) == []
    assert len(gcs.download_mission(vehicle, mission_type=1)) == len(fence)


def test_refused_upload_keeps_the_old_plan(stack, vehicle):
    """An item the vehicle cannot fly ends the upload with an error ACK; the stored plan stays."""
    plan = _plan()
    ack, _ = gcs.upload_mission(vehicle, plan)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED

    bad = _plan()[:3]
    # MAV_CMD_DO_SET_SERVO: a real command, but this vehicle has no servo outputs for it.
    bad[1] = gcs.mission_item_int(1, M.MAV_CMD_DO_SET_SERVO, 0, 0, 0.0, (9, 1500, 0, 0),
                                  frame=M.MAV_FRAME_MISSION)
    ack, requested = gcs.upload_mission(vehicle, bad)
    assert ack is not None, f"no MISSION_ACK (requested {requested})"
    assert ack.type != M.MAV_MISSION_ACCEPTED
    assert ack.type in (M.MAV_MISSION_UNSUPPORTED, M.MAV_MISSION_ERROR), f"ACK {ack.type}"
    assert 2 not in requested, "transfer went on after the refused item"

    # A waypoint 1000 km away is refused as an invalid position (param 5/6 = lat/lon).
    far = _plan()[:2]
    far[1] = gcs.mission_item_int(1, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_E7 + 90_000_000,
                                  HOME_LON_E7, 3.0)
    ack, _ = gcs.upload_mission(vehicle, far)
    assert ack is not None and ack.type in (M.MAV_MISSION_INVALID_PARAM5_X,
                                            M.MAV_MISSION_INVALID_PARAM6_Y), f"ACK {ack.type}"

    # A waypoint without an altitude (NaN z) is refused as param 7.
    nan_z = _plan()[:2]
    nan_z[1] = gcs.mission_item_int(1, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_E7 + 180, HOME_LON_E7, NAN)
    ack, _ = gcs.upload_mission(vehicle, nan_z)
    assert ack is not None and ack.type == M.MAV_MISSION_INVALID_PARAM7, f"ACK {ack and ack.type}"

    got = gcs.download_mission(vehicle)
    assert got is not None
    _assert_items_equal(plan, got)
