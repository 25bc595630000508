"""Ground-station protocol helpers for the interface tests: parameters, missions, flight phases.

Everything here speaks plain MAVLink through a `harness.vehicle.Vehicle` (pymavlink on the API
link), the way a pymavlink script talks to PX4 SITL. Waits are bounded in wall time (so a hung
autopilot fails the test) and, where the protocol is timed by the vehicle, measured in vehicle
time (`time_boot_ms` of its telemetry).
"""
import struct
import time

from pymavlink import mavutil

M = mavutil.mavlink

#: MAV_PARAM_TYPE values that PX4 sends bytewise (the integer's bits in the float field).
INT_TYPES = {
    M.MAV_PARAM_TYPE_UINT8, M.MAV_PARAM_TYPE_INT8, M.MAV_PARAM_TYPE_UINT16,
    M.MAV_PARAM_TYPE_INT16, M.MAV_PARAM_TYPE_UINT32, M.MAV_PARAM_TYPE_INT32,
}


def decode_param(value: float, param_type: int):
    """PARAM_VALUE.param_value as the parameter's value (PX4 bytewise encoding for ints)."""
    if param_type in INT_TYPES:
        return struct.unpack("<i", struct.pack("<f", value))[0]
    return value


def encode_param(value, param_type: int) -> float:
    """The PARAM_SET float for `value` (bytewise for ints, as QGC and MAVSDK do with PX4)."""
    if param_type in INT_TYPES:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def param_id(m) -> str:
    pid = m.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return pid.rstrip("\x00")


class ParamTable:
    """The result of a full parameter download."""

    def __init__(self):
        self.count = None
        self.by_index = {}
        self.counts_seen = set()
        self.duplicates = 0

    def add(self, m):
        self.counts_seen.add(m.param_count)
        if self.count is None:
            self.count = m.param_count
        if m.param_index in self.by_index:
            self.duplicates += 1
        self.by_index[m.param_index] = (param_id(m), decode_param(m.param_value, m.param_type),
                                        m.param_type)

    def complete(self) -> bool:
        return self.count is not None and len(self.by_index) >= self.count

    def missing(self):
        return sorted(set(range(self.count or 0)) - set(self.by_index))

    def by_name(self):
        return {name: (value, ptype, index)
                for index, (name, value, ptype) in self.by_index.items()}


def download_params(v, timeout=20.0, retry_missing=True) -> ParamTable:
    """PARAM_REQUEST_LIST, then (like QGC) PARAM_REQUEST_READ for any index that got lost."""
    v.pump()
    table = ParamTable()
    v.mav.param_request_list_send(v.conn.target_system, 1)
    deadline = time.monotonic() + timeout
    quiet_since = time.monotonic()
    while time.monotonic() < deadline and not table.complete():
        m = v.recv("PARAM_VALUE", timeout=0.5)
        if m is not None:
            table.add(m)
            quiet_since = time.monotonic()
        elif retry_missing and table.count and time.monotonic() - quiet_since > 1.0:
            for index in table.missing()[:20]:
                v.mav.param_request_read_send(v.conn.target_system, 1, b"", index)
    return table


def read_param(v, name: str, timeout=3.0):
    """PARAM_REQUEST_READ by name; the PARAM_VALUE answer (None if none)."""
    v.pump()
    v.mav.param_request_read_send(v.conn.target_system, 1, name.encode(), -1)
    return wait_param_value(v, name, timeout)


def read_param_index(v, index: int, timeout=3.0):
    """PARAM_REQUEST_READ by index; the PARAM_VALUE answer with that index (None if none)."""
    v.pump()
    v.mav.param_request_read_send(v.conn.target_system, 1, b"", index)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv("PARAM_VALUE", timeout=deadline - time.monotonic())
        if m is not None and m.param_index == index:
            return m
    return None


def wait_param_value(v, name: str, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv("PARAM_VALUE", timeout=deadline - time.monotonic())
        if m is not None and param_id(m) == name:
            return m
    return None


def set_param(v, name: str, value, param_type: int, timeout=3.0):
    """PARAM_SET; the PARAM_VALUE echo (None if none)."""
    v.pump()
    v.mav.param_set_send(v.conn.target_system, 1, name.encode(), encode_param(value, param_type),
                         param_type)
    return wait_param_value(v, name, timeout)


# -- missions ----------------------------------------------------------------------------------

def mission_item_int(seq, command, x=0, y=0, z=0.0, params=(0, 0, 0, 0),
                     frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mission_type=0, current=0,
                     autocontinue=1):
    """A MISSION_ITEM_INT message (target 1/1 is filled in when sending)."""
    return dict(seq=seq, frame=frame, command=command, current=current,
                autocontinue=autocontinue, param1=params[0], param2=params[1],
                param3=params[2], param4=params[3], x=int(x), y=int(y), z=float(z),
                mission_type=mission_type)


def upload_mission(v, items, mission_type=0, timeout=15.0):
    """The MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ITEM_INT exchange; returns
    (MISSION_ACK or None, the seqs the vehicle requested, in order)."""
    v.pump()
    ts = v.conn.target_system
    v.mav.mission_count_send(ts, 1, len(items), mission_type)
    requested = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout=1.0)
        if m is None:
            continue
        if getattr(m, "mission_type", 0) != mission_type:
            continue
        if m.get_type() == "MISSION_ACK":
            return m, requested
        requested.append(m.seq)
        it = items[m.seq]
        v.mav.mission_item_int_send(ts, 1, it["seq"], it["frame"], it["command"], it["current"],
                                    it["autocontinue"], it["param1"], it["param2"],
                                    it["param3"], it["param4"], it["x"], it["y"], it["z"],
                                    it["mission_type"])
    return None, requested


def download_mission(v, mission_type=0, timeout=15.0):
    """MISSION_REQUEST_LIST, then MISSION_REQUEST_INT for every item; ends with MISSION_ACK.
    Returns the list of MISSION_ITEM_INT messages (None if the exchange failed)."""
    v.pump()
    ts = v.conn.target_system
    v.mav.mission_request_list_send(ts, 1, mission_type)
    deadline = time.monotonic() + timeout
    count = None
    while time.monotonic() < deadline and count is None:
        m = v.recv("MISSION_COUNT", timeout=1.0)
        if m is not None and m.mission_type == mission_type:
            count = m.count
    if count is None:
        return None
    items = []
    for seq in range(count):
        got = None
        for _attempt in range(5):
            v.mav.mission_request_int_send(ts, 1, seq, mission_type)
            t_end = time.monotonic() + 1.0
            while time.monotonic() < t_end:
                m = v.recv("MISSION_ITEM_INT", timeout=t_end - time.monotonic())
                if m is not None and m.seq == seq and m.mission_type == mission_type:
                    got = m
                    break
            if got is not None:
                break
        if got is None:
            return None
        items.append(got)
    v.mav.mission_ack_send(ts, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return items


# -- flight phases -----------------------------------------------------------------------------

def truth_time_s(truth) -> float:
    """Vehicle (sim) time of the latest ground truth [s]."""
    return truth.odometry.time_usec * 1e-6


def fresh_truth(truth):
    """Drain the truth socket, then take the next datagram: if the socket was not read for a
    while its buffer is full of old state and the kernel dropped the new, so a drain alone can
    end on a stale sample."""
    truth.pump()
    truth.pump(timeout=1.0)
    return truth.odometry


def truth_position(truth):
    """Fresh ground-truth position (north, east, down) [m]."""
    o = fresh_truth(truth)
    return (o.x, o.y, o.z)


def altitude_up(truth) -> float:
    """Height above the origin [m, up] from fresh ground truth."""
    return -fresh_truth(truth).z


def wait_truth(v, truth, predicate, sim_timeout_s, wall_timeout=120.0):
    """Pump telemetry (the sim clock) and truth until `predicate(truth)` holds; returns the
    vehicle time it took [s], or None on timeout."""
    v.pump()
    t0 = v.sim_time_s()
    deadline = time.monotonic() + wall_timeout
    while time.monotonic() < deadline:
        v.recv(timeout=0.2)
        v.pump()
        truth.pump()
        if truth.odometry is not None and predicate(truth):
            return v.sim_time_s() - t0
        if v.sim_time_s() - t0 > sim_timeout_s:
            return None
    return None


def takeoff_to_hover(v, truth, settle_s=3.0):
    """Arm, NAV_TAKEOFF to MIS_TAKEOFF_ALT (PX4: p7 NaN), wait for HOLD at that height above
    the arming point (the vehicle's centre rests ~0.4 m above the origin plane), settle.
    Returns (take-off height [m], truth height above origin of the hover [m])."""
    truth.wait()
    v.wait_sim(0.5)
    ground = altitude_up(truth)
    p = read_param(v, "MIS_TAKEOFF_ALT")
    assert p is not None, "MIS_TAKEOFF_ALT unreadable"
    height = p.param_value
    assert v.arm() == M.MAV_RESULT_ACCEPTED, "arm refused"
    assert v.wait_armed(True, timeout=10), "no armed HEARTBEAT"
    assert v.takeoff() == M.MAV_RESULT_ACCEPTED, "NAV_TAKEOFF refused"
    # PX4: AUTO.TAKEOFF, then AUTO.LOITER (HOLD) once at altitude. Climb at MPC_TKO_SPEED
    # (1.5 m/s) → ~2 s for 2.5 m; the wall timeouts are generous at any speed factor.
    assert v.wait_mode("TAKEOFF", timeout=10), "no TAKEOFF mode"
    assert v.wait_mode("HOLD", timeout=30), "take-off did not end in HOLD"
    target = ground + height
    took = wait_truth(v, truth, lambda t: abs(-t.odometry.z - target) < 0.10, sim_timeout_s=20)
    assert took is not None, f"not at {target:.2f} m: at {altitude_up(truth):.2f} m"
    v.wait_sim(settle_s)
    return height, target


def hover_sample(v, truth, seconds, period_s=0.1):
    """Heights above origin sampled from truth over `seconds` of vehicle time."""
    out = []
    v.pump()
    end = v.sim_time_s() + seconds
    next_t = v.sim_time_s()
    deadline = time.monotonic() + seconds * 10 + 30
    while v.sim_time_s() < end and time.monotonic() < deadline:
        v.recv(timeout=0.2)
        if v.sim_time_s() >= next_t:
            out.append(altitude_up(truth))
            next_t += period_s
    return out


def f32(x: float) -> float:
    """`x` rounded to float32, as it travels in a MAVLink float field."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def wait_heartbeat_state(v, pred, timeout=30.0):
    """Read everything (so the vehicle clock stays current) until an autopilot HEARTBEAT
    satisfies `pred(hb)`; returns the vehicle time [s] it arrived at, or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv(timeout=0.5)
        if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 \
                and pred(m):
            return v.sim_time_s()
    return None


def armed_flag(hb) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
