"""Flight card: one geodesy. A waypoint given in latitude/longitude is flown to where the
simulator's ground truth says that latitude/longitude is, and GLOBAL_POSITION_INT reports the
same point.

The autopilot maps mission items and GLOBAL_POSITION_INT, the plant link maps GPS fixes and the
simulator maps its GPS and ground truth with the one projection of the vehicle contract
(`vehicle-contract/src/geo.rs`, WGS-84 radii at home). When the links used a 6 371 km sphere
instead, a waypoint 100 m north was flown 0.34 m beyond the point the simulator reports as
its latitude.
"""
from pymavlink import mavutil

from harness import gcs

M = mavutil.mavlink
HOME_LAT_E7, HOME_LON_E7 = 280_653_000, -806_236_000
# Metres per 1e-7 degree near 28° N (only to express small residuals in metres).
M_PER_E7_LAT = 0.01108
M_PER_E7_LON = 0.00983
NAN = float("nan")


def _residual_m(lat_a, lon_a, lat_b, lon_b):
    return (((lat_a - lat_b) * M_PER_E7_LAT) ** 2 + ((lon_a - lon_b) * M_PER_E7_LON) ** 2) ** 0.5


def test_waypoint_100m_north_is_where_truth_and_global_position_say(stack, vehicle, truth):
    v = vehicle
    gcs.takeoff_to_hover(v, truth)
    wp_lat_e7 = HOME_LAT_E7 + 9025      # ≈ 100 m north
    plan = [gcs.mission_item_int(0, M.MAV_CMD_NAV_WAYPOINT, wp_lat_e7, HOME_LON_E7, 3.0,
                                 (1.0, 0, 0, NAN))]
    ack, _ = gcs.upload_mission(v, plan)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED, f"MISSION_ACK {ack}"
    assert v.set_mode("MISSION") == M.MAV_RESULT_ACCEPTED
    took = gcs.wait_truth(v, truth, lambda t: t.odometry.x > 95.0, sim_timeout_s=90)
    assert took is not None, f"never got there: truth {gcs.truth_position(truth)}"
    # Let it settle on the point (the mission ends holding the last waypoint).
    v.wait_sim(8.0)

    truth.pump()
    truth.pump(timeout=1.0)
    st = truth.state
    assert st is not None, "no HIL_STATE_QUATERNION from the simulator"
    north_m = truth.odometry.x
    gp = v.recv("GLOBAL_POSITION_INT", timeout=5)
    assert gp is not None, "no GLOBAL_POSITION_INT"

    assert 99.0 < north_m < 101.0, f"flown {north_m:.3f} m north, not about 100 m"
    to_wp = _residual_m(st.lat, st.lon, wp_lat_e7, HOME_LON_E7)
    assert to_wp < 0.02, (f"truth at lat {st.lat} lon {st.lon}: {to_wp:.3f} m from the "
                          f"waypoint {wp_lat_e7} {HOME_LON_E7}")
    reported = _residual_m(gp.lat, gp.lon, st.lat, st.lon)
    assert reported < 0.02, (f"GLOBAL_POSITION_INT {gp.lat} {gp.lon} is {reported:.3f} m from "
                             f"the truth {st.lat} {st.lon}")
