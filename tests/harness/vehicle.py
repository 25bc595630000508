"""Ground-station helpers in ArduPilot autotest vocabulary, timed on the vehicle's sim clock.

`Vehicle` talks to the autopilot's API link exactly as a pymavlink script talks to PX4 SITL
(udpin on 14540+i); `Truth` listens to the simulator's ground-truth stream (19410+i).
"""
import math
import socket
import time

from pymavlink import mavutil

from . import dialect

PX4_MODES = {
    "HOLD": (4, 3),
    "LOITER": (4, 3),
    "TAKEOFF": (4, 2),
    "LAND": (4, 6),
    "RTL": (4, 5),
    "MISSION": (4, 4),
    "OFFBOARD": (6, 0),
    "POSCTL": (3, 0),
}


class Vehicle:
    """A pymavlink connection to one autopilot instance."""

    def __init__(self, port: int, source_system: int = 255, source_component: int = 190):
        dialect.load()
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", dialect="airball",
            source_system=source_system, source_component=source_component)
        self.mav = self.conn.mav
        self.time_boot_ms = 0
        self.texts = []  # every STATUSTEXT seen, in order
        self.last = {}

    def close(self):
        self.conn.close()

    # -- receiving ---------------------------------------------------------------------------
    def recv(self, types=None, timeout=5.0):
        """Next message of one of `types` (wall-clock timeout), tracking the vehicle clock."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.conn.recv_match(type=types, blocking=True,
                                     timeout=max(0.01, deadline - time.monotonic()))
            if m is None:
                continue
            self._note(m)
            return m
        return None

    def _note(self, m):
        t = getattr(m, "time_boot_ms", None)
        if t is not None and m.get_type() != "AIRBALL_POSE_SETPOINT":
            self.time_boot_ms = max(self.time_boot_ms, t)
        self.last[m.get_type()] = m
        if m.get_type() == "STATUSTEXT":
            self.texts.append(m.text)

    def pump(self, timeout=0.0):
        """Drain everything waiting."""
        while True:
            m = self.conn.recv_match(blocking=timeout > 0, timeout=timeout if timeout > 0 else None)
            if m is None:
                return
            self._note(m)
            timeout = 0

    def wait_heartbeat(self, timeout=20.0):
        hb = self.conn.wait_heartbeat(timeout=timeout)
        if hb is None:
            raise TimeoutError("no HEARTBEAT from the autopilot")
        self._note(hb)
        return hb

    def sim_time_s(self):
        return self.time_boot_ms / 1000.0

    def wait_sim(self, seconds, timeout=120.0):
        """Let `seconds` of vehicle time pass."""
        self.pump()
        end = self.time_boot_ms + seconds * 1000.0
        deadline = time.monotonic() + timeout
        while self.time_boot_ms < end:
            if time.monotonic() > deadline:
                raise TimeoutError(f"sim time stuck at {self.time_boot_ms} ms")
            self.recv(timeout=1.0)

    # -- commands ----------------------------------------------------------------------------
    def command_long(self, command, p1=0, p2=0, p3=0, p4=0, p5=0, p6=0, p7=0, timeout=3.0):
        """Send COMMAND_LONG and return the COMMAND_ACK result (None if no ACK)."""
        self.mav.command_long_send(self.conn.target_system, 1, command, 0,
                                   p1, p2, p3, p4, p5, p6, p7)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv("COMMAND_ACK", timeout=deadline - time.monotonic())
            if m is not None and m.command == command:
                return m.result
        return None

    def arm(self, force=False):
        return self.command_long(400, 1, 21196 if force else 0)

    def disarm(self, force=False):
        return self.command_long(400, 0, 21196 if force else 0)

    def set_mode(self, name):
        main, sub = PX4_MODES[name]
        return self.command_long(176, 1, main, sub)

    def takeoff(self, alt_amsl=float("nan")):
        return self.command_long(22, -1, 0, 0, float("nan"), float("nan"), float("nan"), alt_amsl)

    def land(self):
        return self.command_long(21, 0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))

    def heartbeat(self):
        self.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                0, 0, 0)

    def armed(self):
        hb = self.last.get("HEARTBEAT")
        return bool(hb and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def custom_mode(self):
        hb = self.last.get("HEARTBEAT")
        return hb.custom_mode if hb else None

    def wait_armed(self, armed=True, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv("HEARTBEAT", timeout=1.0)
            if m is not None and m.get_srcComponent() == 1 and self.armed() == armed:
                return True
        return False

    def wait_mode(self, name, timeout=20.0):
        main, sub = PX4_MODES[name]
        want = (main << 16) | (sub << 24)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.recv("HEARTBEAT", timeout=1.0)
            if m is not None and m.get_srcComponent() == 1 and m.custom_mode == want:
                return True
        return False

    # -- offboard ----------------------------------------------------------------------------
    def send_position_ned(self, x, y, z, yaw=float("nan")):
        # Ignore velocity (8|16|32), acceleration (64|128|256) and yaw rate (2048); yaw (1024)
        # too when not given: the position-only mask MAVSDK and pymavlink scripts send.
        mask = 2552 | (1024 if math.isnan(yaw) else 0)
        self.mav.set_position_target_local_ned_send(
            0, self.conn.target_system, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask,
            x, y, z, 0, 0, 0, 0, 0, 0, 0 if math.isnan(yaw) else yaw, 0)

    def send_pose(self, t_ms, p, v, a, q, w):
        """AIRBALL_POSE_SETPOINT: a full 6-DOF reference for vehicle time `t_ms`."""
        self.mav.airball_pose_setpoint_send(
            int(t_ms) & 0xFFFFFFFF, self.conn.target_system, 1, 0,
            p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2], list(q), w[0], w[1], w[2])

    # -- state ---------------------------------------------------------------------------------
    def local_position(self, timeout=5.0):
        return self.recv("LOCAL_POSITION_NED", timeout=timeout)


class Truth:
    """Ground truth from the simulator: HIL_STATE_QUATERNION and ODOMETRY on UDP 19410+i."""

    def __init__(self, port: int):
        dialect.load()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="airball")
        self.odometry = None
        self.state = None

    def close(self):
        self.conn.close()

    def pump(self, timeout=0.0):
        got = False
        while True:
            # pymavlink's recv_match treats timeout=0 as already expired: pass None to drain.
            m = self.conn.recv_match(blocking=timeout > 0, timeout=timeout if timeout > 0 else None)
            if m is None:
                return got
            got = True
            if m.get_type() == "ODOMETRY":
                self.odometry = m
            elif m.get_type() == "HIL_STATE_QUATERNION":
                self.state = m
            timeout = 0

    def wait(self, timeout=10.0):
        deadline = time.monotonic() + timeout
        while self.odometry is None and time.monotonic() < deadline:
            self.pump(timeout=0.2)
        if self.odometry is None:
            raise TimeoutError("no ground truth from the simulator")
        return self.odometry

    def position(self):
        o = self.odometry
        return (o.x, o.y, o.z)

    def quaternion(self):
        o = self.odometry
        return tuple(o.q)


def quat_angle_deg(q1, q2):
    """Angle between two attitudes (w, x, y, z), shortest path [deg]."""
    d = abs(sum(a * b for a, b in zip(q1, q2)))
    return math.degrees(2.0 * math.acos(min(1.0, d)))


def free_port_pair_ok(port: int) -> bool:
    """True when a UDP port on 127.0.0.1 can be bound (used to skip busy instances)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()
