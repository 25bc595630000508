#!/usr/bin/env python3
"""Capture the fuzz seed corpus from real client traffic.

Starts `airball-sitl` and `airball-autopilot` on instance 31 (ports 4591, 14571/14611,
14481/18601, 19441), puts a recording proxy in front of every autopilot ingress, and drives the
vehicle the way ground stations do:

* pymavlink (the test harness's `Vehicle`, on the API link): connect, parameter list / read /
  set, mission upload and download (mission, fence, rally; clear), arm, take-off, offboard
  position and Air-Ball pose setpoints, SET_MESSAGE_INTERVAL, PING, TIMESYNC, REQUEST_MESSAGE,
  MAVLink 1 frames, signed frames and SETUP_SIGNING, and the malformed datagrams of the
  robustness tests;
* pymavlink on the GCS link (QGC-like: heartbeat, SET_MODE, commands);
* MAVProxy (GCS link) and MAVSDK (API link) connecting, when installed in the interpreter.

Proxies (client-facing ports are instance 32's, so everything stays in instances 31-39):

    client ⇄ 127.0.0.1:14612 ⇄ proxy ⇄ 127.0.0.1:14611 (autopilot API link; remote 14571 = proxy)
    client ⇄ 127.0.0.1:18602 ⇄ proxy ⇄ 127.0.0.1:18601 (autopilot GCS link; remote 14481 = proxy)
    autopilot → 127.0.0.1:4592 (proxy) → 127.0.0.1:4591 (simulator), both directions recorded

Every datagram that reaches the autopilot and every TCP read on the HIL link is recorded with
its wall time. Each scenario phase becomes one corpus file:

* fuzz/corpus/autopilot_gcs_ingress/<phase>: the phase's datagrams as `gcs_ingress` records
  (op byte: link, end of poll, time step from the real gap × speed factor; u16 length; bytes);
* fuzz/corpus/sitl_hil_ingress/<phase>: the autopilot → simulator TCP reads of the phase as
  `fuzz_hil` chunks (capped), so lockstep, arming and flight commands are covered;
* fuzz/corpus/autopilot_plant_decode/<phase>: simulator → autopilot bytes (op byte 0, capped).

Usage (from the repository root, binaries built first):

    CARGO_TARGET_DIR=/work/target-h1 cargo build -p sitl -p autopilot
    AIRBALL_BIN_DIR=/work/target-h1/debug .venv/bin/python fuzz/capture/capture_corpus.py

Only processes started here are stopped, by PID.
"""
import argparse
import math
import os
import select
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))

from harness import badframes, dialect, gcs, processes  # noqa: E402
from harness.vehicle import Truth, Vehicle  # noqa: E402

M = dialect.load()

INSTANCE = 31          # the stack
PROXY = INSTANCE + 1   # the client-facing proxy ports use this instance's port numbers
SPEED = 5.0            # sim time per wall time (the pytest stack's speed-up)

HIL_MAX_CHUNKS = 200          # per HIL corpus file
PLANT_MAX_BYTES = 4 * 1024    # per plant corpus file


class Recorder:
    """Thread-safe event log: (wall time, kind, bytes); kinds 'gcs', 'api', 'up', 'down'."""

    def __init__(self):
        self.lock = threading.Lock()
        self.events = []
        self.phases = []   # (name, start wall time)

    def add(self, kind, data):
        with self.lock:
            self.events.append((time.monotonic(), kind, bytes(data)))

    def phase(self, name):
        with self.lock:
            self.phases.append((name, time.monotonic()))
        print(f"-- {name}", flush=True)

    def by_phase(self):
        """{phase: [events]} (events before the first phase are dropped)."""
        with self.lock:
            events = list(self.events)
            phases = list(self.phases) + [("<end>", math.inf)]
        out = {}
        for (name, t0), (_, t1) in zip(phases, phases[1:]):
            out[name] = [e for e in events if t0 <= e[0] < t1]
        return out


class UdpProxy(threading.Thread):
    """Relay one autopilot link: `vehicle_side` is the autopilot's remote (it sends there);
    clients talk to `client_side`. Datagrams towards the autopilot are recorded."""

    def __init__(self, rec, kind, vehicle_side, autopilot_addr, client_side, client_addr):
        super().__init__(daemon=True)
        self.rec, self.kind = rec, kind
        self.vs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vs.bind(("127.0.0.1", vehicle_side))
        self.cs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.cs.bind(("127.0.0.1", client_side))
        self.autopilot = ("127.0.0.1", autopilot_addr)
        self.client = ("127.0.0.1", client_addr)   # where unsolicited vehicle traffic goes
        self.stop = False

    def run(self):
        while not self.stop:
            r, _, _ = select.select([self.vs, self.cs], [], [], 0.1)
            for s in r:
                try:
                    data, src = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.vs:
                    try:
                        self.cs.sendto(data, self.client)
                    except OSError:
                        pass
                else:
                    # Replies go back to whoever last spoke (pymavlink udpin, MAVProxy, MAVSDK).
                    self.client = src
                    self.rec.add(self.kind, data)
                    self.vs.sendto(data, self.autopilot)


class TcpProxy(threading.Thread):
    """The HIL link: accept the autopilot on `listen`, connect to the simulator at `sim`."""

    def __init__(self, rec, listen, sim):
        super().__init__(daemon=True)
        self.rec, self.sim = rec, sim
        self.ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.ls.bind(("127.0.0.1", listen))
        self.ls.listen(1)
        self.stop = False

    def run(self):
        self.ls.settimeout(0.2)
        while not self.stop:
            try:
                ap, _ = self.ls.accept()
            except socket.timeout:
                continue
            sim = socket.create_connection(("127.0.0.1", self.sim))
            for s in (ap, sim):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            pairs = {ap: (sim, "up"), sim: (ap, "down")}
            alive = True
            while alive and not self.stop:
                r, _, _ = select.select(list(pairs), [], [], 0.2)
                for s in r:
                    try:
                        data = s.recv(65536)
                    except OSError:
                        data = b""
                    if not data:
                        alive = False
                        break
                    other, kind = pairs[s]
                    self.rec.add(kind, data)
                    try:
                        other.sendall(data)
                    except OSError:
                        alive = False
                        break
            ap.close()
            sim.close()


# -- corpus encoding (the formats of autopilot::link::fuzzing and sitl ...::ingress::fuzzing) --

def gcs_records(events):
    out = bytearray()
    last = None
    for t, kind, data in events:
        if kind not in ("gcs", "api"):
            continue
        gap_ms = 0.0 if last is None else (t - last) * 1000.0 * SPEED
        last = t
        k = min(31, int(math.sqrt(max(gap_ms, 0.0))))
        link = 0 if kind == "gcs" else 1
        op = link | (1 << 2) | (k << 3)          # end the poll after every datagram
        out += bytes([op]) + struct.pack("<H", len(data)) + data
    return bytes(out)


def hil_chunks(events):
    out = bytearray()
    n = 0
    for _, kind, data in events:
        if kind != "up" or n >= HIL_MAX_CHUNKS:
            continue
        for i in range(0, len(data), 0xFFFF):
            part = data[i:i + 0xFFFF]
            out += bytes([1]) + struct.pack("<H", len(part)) + part   # 1 freewheel period
        n += 1
    return bytes(out)


def plant_stream(events):
    data = b"".join(d for _, kind, d in events if kind == "down")
    return b"\x00" + data[:PLANT_MAX_BYTES]


# -- scenarios ---------------------------------------------------------------------------------

def scenario(rec, v, truth, gcs_v):
    ts = v.conn.target_system

    rec.phase("api_connect")
    v.wait_heartbeat(timeout=30)
    v.heartbeat()
    v.mav.request_data_stream_send(ts, 1, 0, 4, 1)
    v.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    v.command_long(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    v.wait_sim(0.5)

    rec.phase("api_param_list")
    table = gcs.download_params(v)
    print(f"   {len(table.by_name())} parameters")

    rec.phase("api_param_read_set")
    gcs.read_param(v, "MIS_TAKEOFF_ALT")
    gcs.read_param_index(v, 3)
    gcs.set_param(v, "MIS_TAKEOFF_ALT", 3.0, M.MAV_PARAM_TYPE_REAL32)
    gcs.set_param(v, "COM_OF_LOSS_T", 1.5, M.MAV_PARAM_TYPE_REAL32)
    gcs.set_param(v, "NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32, timeout=0.5)
    gcs.set_param(v, "SYS_AUTOSTART", 52000, M.MAV_PARAM_TYPE_INT32)
    v.mav.param_set_send(ts, 1, b"MIS_TAKEOFF_ALT", 2.5, 0)   # param_type 0 (pymavlink)
    v.wait_sim(0.3)

    rec.phase("api_mission_upload_download")
    lat, lon = 280653000, -806236000
    items = [
        gcs.mission_item_int(0, M.MAV_CMD_NAV_TAKEOFF, lat, lon, 3.0),
        gcs.mission_item_int(1, M.MAV_CMD_NAV_WAYPOINT, lat + 50, lon, 3.0),
        gcs.mission_item_int(2, 52100, lat + 50, lon + 50, 3.0, params=(0, 30, 0, 45)),
        gcs.mission_item_int(3, M.MAV_CMD_NAV_LAND, lat, lon, 0.0),
    ]
    gcs.upload_mission(v, items)
    gcs.download_mission(v)
    fence = [gcs.mission_item_int(i, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                  lat + dx, lon + dy, 0, params=(4, 0, 0, 0),
                                  frame=M.MAV_FRAME_GLOBAL, mission_type=1)
             for i, (dx, dy) in enumerate([(-900, -900), (900, -900), (900, 900), (-900, 900)])]
    gcs.upload_mission(v, fence, mission_type=1)
    gcs.download_mission(v, mission_type=1)
    rally = [gcs.mission_item_int(0, M.MAV_CMD_NAV_RALLY_POINT, lat, lon + 100, 5.0,
                                  mission_type=2)]
    gcs.upload_mission(v, rally, mission_type=2)
    v.mav.mission_set_current_send(ts, 1, 1)
    v.mav.mission_clear_all_send(ts, 1, 2)
    v.mav.mission_request_list_send(ts, 1, 0)
    v.mav.mission_request_send(ts, 1, 0, 0)          # the float request (old clients)
    v.wait_sim(0.5)

    rec.phase("api_streams_ping_timesync")
    v.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 20000)
    v.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 10000)
    v.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, -1)
    v.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, 0)
    v.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    v.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    for i in range(3):
        v.mav.ping_send(int(time.time() * 1e6), i, 0, 0)
        v.mav.timesync_send(0, time.monotonic_ns())
        v.wait_sim(0.1)
    v.mav.file_transfer_protocol_send(0, ts, 1, [0] * 251)
    v.command_long(31000, 1, 2, 3)                     # an id the dialect lacks
    v.wait_sim(0.3)

    rec.phase("api_arm_takeoff")
    gcs.takeoff_to_hover(v, truth, settle_s=1.0)

    rec.phase("api_offboard")
    n, e, d = gcs.truth_position(truth)
    for _ in range(15):
        v.send_position_ned(n, e, d)
        v.wait_sim(0.05)
    v.set_mode("OFFBOARD")
    for i in range(40):
        v.send_position_ned(n + 0.02 * i, e, d, yaw=0.01 * i)
        v.wait_sim(0.05)
    v.mav.set_attitude_target_send(0, ts, 1, 0b00000111, [1, 0, 0, 0], 0, 0, 0, 0.5)
    v.send_position_ned(float("nan"), e, d)            # refused (NaN position)
    v.wait_sim(0.2)

    rec.phase("api_pose_setpoints")
    for i in range(30):
        a = 0.02 * i
        v.send_pose(v.time_boot_ms, (n + 0.8, e, d), (0, 0, 0), (0, 0, 0),
                    (math.cos(a / 2), math.sin(a / 2), 0, 0), (0.1, 0, 0))
        v.wait_sim(0.05)

    rec.phase("gcs_link_commands")
    gcs_v.wait_heartbeat(timeout=10)
    for _ in range(3):
        gcs_v.heartbeat()
        gcs_v.wait_sim(0.2)
    gcs_v.mav.set_mode_send(ts, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16 | 3 << 24)
    gcs_v.command_long(M.MAV_CMD_DO_SET_MODE, 1, 4, 3)
    gcs_v.mav.param_request_read_send(ts, 1, b"COM_OF_LOSS_T", -1)
    gcs_v.mav.mission_request_list_send(ts, 1, 0)
    gcs_v.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_PROTOCOL_VERSION)
    gcs_v.wait_sim(0.3)

    rec.phase("api_mavlink1_frames")
    enc1 = M.MAVLink(None, srcSystem=255, srcComponent=190)
    for msg in (enc1.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
                enc1.command_long_encode(ts, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0,
                                         0, 0),
                enc1.param_request_read_encode(ts, 1, b"MIS_TAKEOFF_ALT", -1)):
        v.conn.write(msg.pack(enc1, force_mavlink1=True))
        v.wait_sim(0.1)

    rec.phase("api_signed_frames")
    key = bytes(range(32))
    v.mav.setup_signing_send(ts, 1, list(key), int((time.time() - 1420070400) * 1e5))
    v.conn.setup_signing(key, sign_outgoing=True, link_id=1)
    v.heartbeat()
    v.mav.ping_send(int(time.time() * 1e6), 7, 0, 0)
    v.mav.command_long_send(ts, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    v.send_position_ned(n, e, d)
    v.wait_sim(0.3)
    v.conn.disable_signing()
    v.heartbeat()
    v.wait_sim(0.2)

    rec.phase("api_bad_frames")
    v2, v1 = badframes.dangerous_frames(ts)
    for f in v2 + v1:
        bad = bytearray(f)
        bad[len(bad) // 2] ^= 0x40
        for dgram in (bytes(bad), f[: len(f) // 2], b"\x00\x01\x02" + f[:12],
                      badframes.reframe_v2(f, 0x02) if f[0] == 0xFD else f[:-1]):
            v.conn.write(dgram)      # one raw datagram (udpin: to the peer it heard)
    v.mav.command_long_send(ts, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    v.wait_sim(0.3)

    rec.phase("api_land")
    v.land()
    v.wait_mode("LAND", timeout=10)
    v.wait_sim(2.0)
    v.disarm(force=True)
    v.wait_sim(0.3)


def mavproxy_phase(rec, tmp):
    script = Path(sys.executable).parent / "mavproxy.py"
    if not script.exists():
        print("   (no MAVProxy in this interpreter: skipped)")
        return
    rec.phase("gcs_mavproxy_connect")
    log = open(tmp / "mavproxy.log", "wb")
    env = dict(os.environ, MAVLINK20="1")
    p = subprocess.Popen([sys.executable, "-u", str(script),
                          f"--master=udpin:127.0.0.1:{14450 + PROXY}", "--daemon",
                          f"--state-basedir={tmp}", "--default-modules=link,param,wp,mode,cmdlong"],
                         stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                         env=env, cwd=tmp)
    try:
        time.sleep(12.0)
    finally:
        p.terminate()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)
        log.close()


def mavsdk_phase(rec):
    try:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.info import Info
        from mavsdk.plugins.param import Param
    except ImportError:
        print("   (no MAVSDK in this interpreter: skipped)")
        return
    rec.phase("api_mavsdk_connect")
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(f"udpin://127.0.0.1:{14540 + PROXY}")
    system = sdk.first_autopilot(20.0)
    if system is not None:
        for _ in range(20):
            try:
                Info(system).get_version()
                break
            except Exception:
                time.sleep(0.1)
        param = Param(system)
        param.get_param_float("MIS_TAKEOFF_ALT")
        param.get_param_int("SYS_AUTOSTART")
        time.sleep(2.0)
    sdk.destroy()


def write_corpus(rec, out_root):
    phases = rec.by_phase()
    dirs = {t: out_root / t for t in ("autopilot_gcs_ingress", "sitl_hil_ingress",
                                      "autopilot_plant_decode")}
    for d in dirs.values():
        d.mkdir(parents=True, exist_ok=True)
        for old in d.glob("capture_*"):
            old.unlink()
    for name, events in phases.items():
        if name.startswith("<"):
            continue
        g = gcs_records(events)
        if g:
            (dirs["autopilot_gcs_ingress"] / f"capture_{name}").write_bytes(g)
        h = hil_chunks(events)
        if h:
            (dirs["sitl_hil_ingress"] / f"capture_{name}").write_bytes(h)
        p = plant_stream(events)
        if len(p) > 1:
            (dirs["autopilot_plant_decode"] / f"capture_{name}").write_bytes(p)
        kinds = {k: sum(1 for e in events if e[1] == k) for k in ("gcs", "api", "up", "down")}
        print(f"{name:32s} {kinds}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "fuzz" / "corpus")
    ap.add_argument("--no-clients", action="store_true", help="skip MAVProxy and MAVSDK")
    args = ap.parse_args()

    rec = Recorder()
    tmp = Path(tempfile.mkdtemp(prefix="airball-capture-"))
    # The autopilot's remotes are the proxies' vehicle-facing sockets.
    api = UdpProxy(rec, "api", 14540 + INSTANCE, 14580 + INSTANCE, 14580 + PROXY, 14540 + PROXY)
    gcsp = UdpProxy(rec, "gcs", 14450 + INSTANCE, 18570 + INSTANCE, 18570 + PROXY, 14450 + PROXY)
    hil = TcpProxy(rec, 4560 + PROXY, 4560 + INSTANCE)
    for t in (api, gcsp, hil):
        t.start()
    sim = autopilot = None
    rec.phase("hil_connect")
    try:
        sim = processes.start("airball-sitl", ["--instance", INSTANCE, "--speed-factor", SPEED],
                              tmp, ready_text="listening")
        autopilot = processes.start(
            "airball-autopilot",
            ["--instance", INSTANCE, "--params", tmp / "params.toml",
             "--sim", f"tcp:127.0.0.1:{4560 + PROXY}",
             "--gcs-remote", f"127.0.0.1:{14450 + INSTANCE}"],
            tmp, ready_text="airball-autopilot")
        time.sleep(1.0)
        v = Vehicle(14540 + PROXY)
        gcs_v = Vehicle(14450 + PROXY)
        truth = Truth(19410 + INSTANCE)
        scenario(rec, v, truth, gcs_v)
        v.close()
        gcs_v.close()
        if not args.no_clients:
            mavsdk_phase(rec)
            mavproxy_phase(rec, tmp)
        rec.phase("<stop>")
        truth.close()
    finally:
        for p in (autopilot, sim):
            if p is not None:
                p.stop()
        for t in (api, gcsp, hil):
            t.stop = True
    write_corpus(rec, args.out)
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
