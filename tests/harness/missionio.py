"""Mission protocol exchanges for the bad-input tests: a small plan near home, single items
sent by hand, and an upload that swaps one item for a bad one (MAVLink mission protocol,
mavlink_compat.md §7)."""
from pymavlink import mavutil

from . import gcs

M = mavutil.mavlink
NAN = float("nan")
HOME_LAT_E7, HOME_LON_E7 = 280_653_000, -806_236_000


def plan():
    """Take off, one waypoint 2 m north, land."""
    it = gcs.mission_item_int
    return [
        it(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 2.5, (0, 0, 0, NAN)),
        it(1, M.MAV_CMD_NAV_WAYPOINT, HOME_LAT_E7 + 180, HOME_LON_E7, 3.0, (1.5, 0.3, 0, NAN)),
        it(2, M.MAV_CMD_NAV_LAND, HOME_LAT_E7, HOME_LON_E7, 0.0, (0, 0, 0, NAN)),
    ]


def send_item(v, it, mission_type=None):
    """MISSION_ITEM_INT for item dict `it` (optionally claiming another mission type)."""
    v.mav.mission_item_int_send(v.conn.target_system, 1, it["seq"], it["frame"], it["command"],
                                it["current"], it["autocontinue"], it["param1"], it["param2"],
                                it["param3"], it["param4"], it["x"], it["y"], it["z"],
                                it["mission_type"] if mission_type is None else mission_type)


def is_ack(m):
    """Predicate: a MISSION_ACK."""
    return m.get_type() == "MISSION_ACK"


def is_request(seq):
    """Predicate: a MISSION_REQUEST_INT for `seq`."""
    return lambda m: m.get_type() == "MISSION_REQUEST_INT" and m.seq == seq


def upload_with_bad(w, v, items, bad_seq, bad_item):
    """Upload `items` with item `bad_seq` replaced by `bad_item`; returns (ACK, requests)."""
    requested = []
    ts = v.conn.target_system
    m = w.exchange(lambda: v.mav.mission_count_send(ts, 1, len(items), 0),
                   lambda m: is_ack(m) or is_request(0)(m))
    while m is not None and not is_ack(m):
        seq = m.seq
        requested.append(seq)
        it = bad_item if seq == bad_seq else items[seq]
        # The answer to this item is the ACK or the request for the next one; a re-request of
        # this one (the vehicle's 250 ms retry racing our answer) is already answered.
        m = w.exchange(lambda: send_item(v, it), lambda m: is_ack(m) or is_request(seq + 1)(m))
    return m, requested
