"""Nothing lost: parameters under kill -9, and the logs of a killed `airball fly`.

DESIGN §8: "bad input never ... loses a parameter or a log". Two ways to lose one:

1. The autopilot dies while it saves parameters. persist.rs writes a temporary file, fsyncs it
   and renames it over the old one, so a kill at any instant must leave either the old or the
   new file, never a torn one, and every PARAM_SET the autopilot already acknowledged (its
   PARAM_VALUE echo goes out only once the save writer thread has the value on disk) must be
   on disk. Every other kill lands inside a save by construction, not by luck: the writer's
   test-only hook (AIRBALL_TEST_HOLD_SAVE, params/writer.rs) holds an armed save after its
   temporary file is fsynced and before the rename, and says so on a FIFO; the test kills then.
   The file cannot be written (a directory where the temporary file goes, a parameter path
   under a regular file; both fail for root too): the PARAM_SET is refused with the value on
   disk, the upload with MAV_MISSION_ERROR, a STATUSTEXT names the file and the OS error, and
   a restarted autopilot has what the vehicle said it had.
2. `airball fly` dies mid-flight. Its CSV log and tlog are written through buffers; whatever
   sat in a buffer at the kill is gone, so the runner must flush at a bounded interval and
   the files must read back up to about that interval before the kill.
"""
import csv
import os
import random
import select
import signal
import subprocess
import time
from pathlib import Path

from pymavlink import mavutil

from harness import dialect, gcs, paramfile, processes, proctree
from harness.vehicle import Vehicle

M = mavutil.mavlink
INT32, REAL32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32

# Parameters the hammer writes: none of them changes how the vehicle connects or behaves on the
# ground (ids, battery figures, mission speeds). (name, int?, low, high) with the registry's
# ranges; integers stay below 2^23 so their bytewise float is a denormal, never an integral
# float that a tolerant decoder would read as a C-cast (mavlink_compat.md §6.2).
HAMMERED = [
    ("CAL_MAG1_ID", True, 0, 2**23 - 1),
    ("CAL_MAG2_ID", True, 0, 2**23 - 1),
    ("CAL_MAG3_ID", True, 0, 2**23 - 1),
    ("CAL_MAG1_ROT", True, -1, 40),
    ("CAL_MAG2_ROT", True, -1, 40),
    ("TRIG_MODE", True, 0, 4),
    ("UAVCAN_ENABLE", True, 0, 3),
    ("BAT_N_CELLS", True, 1, 16),
    ("SENS_DPRES_OFF", False, -1000.0, 1000.0),
    ("BAT_V_CHARGED", False, 3.0, 4.5),
    ("BAT_V_EMPTY", False, 2.5, 4.0),
    ("BAT_V_LOAD_DROP", False, 0.0, 0.5),
    ("BAT_CAPACITY", False, -1.0, 100000.0),
    ("SIM_BAT_DRAIN", False, 1.0, 86400.0),
    ("SIM_BAT_MIN_PCT", False, 0.0, 100.0),
    ("MIS_TAKEOFF_ALT", False, 0.0, 80.0),
    ("RTL_RETURN_ALT", False, 0.0, 150.0),
    ("RTL_DESCEND_ALT", False, 0.0, 100.0),
    ("MPC_XY_CRUISE", False, 0.0, 20.0),
    ("NAV_ACC_RAD", False, 0.01, 10.0),
]
KILLS = 24
SEED = 6_2024
WINDOW = 32          # PARAM_SETs in flight at once (no UDP loss on loopback at this depth)
DRAIN = 200          # messages read per round of the hammer at most


class Pending:
    """One PARAM_SET sent in this round."""

    __slots__ = ("name", "value", "acked")

    def __init__(self, name, value):
        self.name, self.value, self.acked = name, value, False


def _random_set(rng):
    name, is_int, lo, hi = rng.choice(HAMMERED)
    if is_int:
        value = rng.randint(lo, hi)
        # Both client encodings: bytewise INT32 (QGC, MAVSDK, MAVProxy) and REAL32 with the
        # C-cast value (pymavlink's param_set_send default); negatives only as REAL32 (their
        # bytewise pattern is a NaN).
        wire = REAL32 if value < 0 or rng.random() < 0.3 else INT32
    else:
        value = paramfile.f32(rng.uniform(lo, hi))
        wire = REAL32
    return name, value, wire


def _send_set(v, name, value, wire):
    encoded = gcs.encode_param(value, wire) if wire == INT32 else float(value)
    v.mav.param_set_send(v.conn.target_system, 1, name.encode(), encoded, wire)


def _allowed(name, before, sent):
    """Values `name` may hold on disk after the kill: the newest acknowledged one (or the value
    before the round if none was), or any value sent after it (in flight or lost)."""
    mine = [p for p in sent if p.name == name]
    last_ack = max((i for i, p in enumerate(mine) if p.acked), default=None)
    if last_ack is None:
        return [before] + [p.value for p in mine]
    return [p.value for p in mine[last_ack:]]


class Hammer:
    """PARAM_SETs, WINDOW in flight, for one round between kills; `sent` lists every set in
    send order with its acknowledgement (a PARAM_VALUE echo with the same name and value)."""

    def __init__(self, v, rng):
        self.v, self.rng = v, rng
        self.sent = []
        self.by_name = {}         # name → its sets in send order
        self.matched = {}         # name → index in by_name[name] after the last matched echo
        self.in_flight = []       # [(Pending, wall time sent)]: pacing only, not matching
        self.acked = 0

    def _echo(self, name, got):
        # The vehicle answers the sets of a name in the order they were sent (loopback UDP
        # does not reorder; it may drop). The echo belongs to the first set of that name after
        # the last matched one with that value; the sets skipped were processed before it.
        # A set whose own echo was lost may take a later one's echo: that only marks an
        # earlier set acknowledged, which allows more values on disk, never fewer. A set that
        # timed out of `in_flight` stays matchable (its echo may come late).
        sets = self.by_name.get(name, [])
        start = self.matched.get(name, 0)
        hit = next((i for i in range(start, len(sets))
                    if paramfile.same_value(sets[i].value, got)), None)
        if hit is not None:
            sets[hit].acked = True
            self.acked += 1
            self.matched[name] = hit + 1

    def run(self, done):
        """Until `done(acked)` (acknowledged so far this round) says stop."""
        v = self.v
        while not done(self.acked):
            now = time.monotonic()
            # Unanswered for 0.5 s: lost or held behind a held save; stop waiting for it.
            self.in_flight = [(p, t) for p, t in self.in_flight if not p.acked and now - t < 0.5]
            while len(self.in_flight) < WINDOW:
                name, value, wire = _random_set(self.rng)
                p = Pending(name, value)
                self.sent.append(p)
                self.by_name.setdefault(name, []).append(p)
                self.in_flight.append((p, now))
                _send_set(v, name, value, wire)
            # A bounded drain: recv_match(type=...) would read until the socket is empty,
            # which never happens while a loaded machine's Python parses slower than the
            # telemetry arrives; the loop must get back to `done` and the hold FIFO. (What the
            # kernel drops meanwhile is at worst an acknowledgement: see `_echo`.)
            for _ in range(DRAIN):
                m = v.conn.recv_msg()
                if m is None:
                    time.sleep(0.001)      # the socket is empty: let the vehicle answer
                    break
                if m.get_type() == "PARAM_VALUE":
                    self._echo(gcs.param_id(m), gcs.decode_param(m.param_value, m.param_type))


class SaveHold:
    """The writer's test-only hold hook (params/writer.rs): `arm` makes the next save stop
    between its fsynced temporary file and the rename and write the temporary's path to the
    FIFO `held`. The FIFO is opened read-write and non-blocking here, so the writer's open
    never waits for us and `held()` is a plain poll."""

    def __init__(self, d: Path):
        self.dir = d
        d.mkdir()
        os.mkfifo(d / "held")
        os.mkfifo(d / "release")
        self.fd = os.open(d / "held", os.O_RDWR | os.O_NONBLOCK)

    def arm(self):
        (self.dir / "arm").write_text("")

    def held(self):
        """The held save's temporary file, once a save is held (else None)."""
        if not select.select([self.fd], [], [], 0)[0]:
            return None
        return os.read(self.fd, 4096).decode().strip()

    def close(self):
        os.close(self.fd)


#: Hang guard for a kill that waits for a held save (the hammer keeps changing values, so the
#: next save comes within milliseconds; this only turns a broken hook into a failure).
HOLD_GUARD_S = 120.0


def test_kill9_during_parameter_saves_never_loses_or_tears_the_file(stack_factory, test_dir,
                                                                    monkeypatch):
    """24 SIGKILLs while PARAM_SETs stream in, every other one inside a held save (temporary
    file written and fsynced, not renamed): after each, the file parses, every hammered value
    is the old or a sent one, every acknowledged set is on disk, nothing else changed, and the
    restarted autopilot loads exactly the file (no 'corrupt file' fallback)."""
    hold = SaveHold(test_dir / "hold")
    monkeypatch.setenv("AIRBALL_TEST_HOLD_SAVE", str(hold.dir))
    stack = stack_factory(speed_factor="5").start()
    v = Vehicle(stack.ports.api_remote)
    v.wait_heartbeat(timeout=30)
    table = gcs.download_params(v)
    assert table.complete(), f"parameter download incomplete: missing {table.missing()[:10]}"
    defaults = {name: value for name, (value, _t, _i) in table.by_name().items()}
    for name, *_ in HAMMERED:
        assert name in defaults, f"{name} not in the autopilot's table"

    rng = random.Random(SEED)
    path = stack.params_file
    tmp = path.parent / f".{path.name}.tmp"
    acked_total = sent_total = held_kills = 0
    before = paramfile.effective(paramfile.read(path), defaults)
    for k in range(KILLS):
        # Seeded kill moment: after a seeded number of acknowledged sets.
        target = rng.randint(1, 150)
        hammer = Hammer(v, rng)
        hammer.run(lambda acked: acked >= target)
        if k % 2 == 0:
            # Inside a save: arm the hook and keep changing values until a save is held.
            hold.arm()
            guard = time.monotonic() + HOLD_GUARD_S
            held = []

            def is_held(_acked):
                assert time.monotonic() < guard, f"kill {k}: no save was held"
                held.append(hold.held())
                return held[-1] is not None

            hammer.run(is_held)
            assert Path(held[-1]) == tmp, held[-1]
            assert tmp.exists(), f"kill {k}: held save without its temporary file"
            paramfile.read(tmp)            # complete and fsynced before the rename
        stack.autopilot.kill9()
        sent = hammer.sent
        sent_total += len(sent)
        acked_total += sum(p.acked for p in sent)
        if k % 2 == 0:
            held_kills += tmp.exists()

        try:
            on_disk = paramfile.read(path)
        except paramfile.ParamFileError as e:
            raise AssertionError(f"kill {k}: torn parameter file: {e}")
        now = paramfile.effective(on_disk, defaults)
        assert set(on_disk) <= set(defaults), \
            f"kill {k}: unknown names {set(on_disk) - set(defaults)}"
        for name in defaults:
            allowed = _allowed(name, before[name], sent)
            assert any(paramfile.same_value(now[name], a) for a in allowed), (
                f"kill {k}: {name} = {now[name]} on disk; allowed {allowed[:5]}"
                f"{'…' if len(allowed) > 5 else ''} (before {before[name]})")

        # The restarted autopilot loads exactly this file (and clears the temporary).
        v.pump()
        stack.start_autopilot()
        v.wait_heartbeat(timeout=20)
        log = stack.autopilot.log_text()
        assert "unusable" not in log and "corrupt" not in log, f"kill {k}: {log}"
        assert not tmp.exists(), f"kill {k}: stale temporary file kept after the restart"
        live = gcs.download_params(v)
        assert live.complete(), f"kill {k}: download after restart incomplete"
        live_values = {n: val for n, (val, _t, _i) in live.by_name().items()}
        for name in defaults:
            assert paramfile.same_value(live_values[name], now[name]), \
                f"kill {k}: {name} = {live_values[name]} loaded, {now[name]} on disk"
        before = now
    stack.stop()
    hold.close()
    print(f"\n{KILLS} kills, {sent_total} PARAM_SETs sent, {acked_total} acknowledged, "
          f"{held_kills} kills inside a held save (temporary file present)")
    assert held_kills == KILLS // 2


# -- the file cannot be written -----------------------------------------------------------------

def _plan(north_e7):
    it = gcs.mission_item_int
    return [it(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 2.5, (0, 0, 0, float("nan"))),
            it(1, M.MAV_CMD_NAV_WAYPOINT, 280_653_000 + north_e7, -806_236_000, 3.0),
            it(2, M.MAV_CMD_NAV_LAND, 280_653_000, -806_236_000, 0.0)]


def _same_plan(got, plan):
    return got is not None and [(g.command, g.x, g.y, g.z) for g in got] == \
        [(p["command"], p["x"], p["y"], p["z"]) for p in plan]


def _texts(g):
    """Every STATUSTEXT the ground-station link `g` has received (they go to every link; the
    api-link helpers filter by type and drop them). A text is queued before the answer it
    explains and sent first, so it is in `g`'s socket once that answer has arrived."""
    g.pump(0.2)
    return "".join(g.texts)


def test_param_set_and_upload_refused_when_the_files_cannot_be_written(stack_factory):
    """A set and an upload that cannot be saved (a directory sits where each save's temporary
    file goes: EEXIST, also for root) are refused: the old value echoed, MAV_MISSION_ERROR, a
    STATUSTEXT with the file and the OS error; the vehicle keeps what is on disk, and so does a
    restarted autopilot. With the cause gone, saves work again."""
    stack = stack_factory(speed_factor="5").start()
    v = Vehicle(stack.ports.api_remote)
    g = Vehicle(stack.ports.gcs_remote)
    v.wait_heartbeat(timeout=30)
    g.wait_heartbeat(timeout=30)
    name = "MPC_XY_CRUISE"                      # default 5.0, range 0..20
    m = gcs.set_param(v, name, 3.5, REAL32)
    assert m is not None and m.param_value == 3.5
    first = _plan(180)
    ack, _ = gcs.upload_mission(v, first)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED

    path = stack.params_file
    blockers = [path.parent / f".{path.name}.tmp", path.parent / f".{path.name}.mission.tmp"]
    for b in blockers:
        b.mkdir()
        (b / "keep").write_text("")            # not removable as a stale temporary file
    g.pump()
    g.texts.clear()
    m = gcs.set_param(v, name, 4.25, REAL32)
    assert m is not None, "PARAM_SET not answered"
    assert m.param_value == 3.5, f"refused set echoed {m.param_value}, on disk 3.5"
    text = _texts(g)
    assert "not saved" in text and "os error" in text and f".{path.name}.tmp" in text, text
    m = gcs.read_param(v, name)
    assert m is not None and m.param_value == 3.5

    g.texts.clear()
    second = _plan(900)
    ack, _ = gcs.upload_mission(v, second)
    assert ack is not None and ack.type == M.MAV_MISSION_ERROR, ack
    text = _texts(g)
    assert "Mission not saved" in text and "os error" in text, text
    assert _same_plan(gcs.download_mission(v), first)

    stack.autopilot.kill9()
    stack.start_autopilot()
    v.wait_heartbeat(timeout=20)
    m = gcs.read_param(v, name)
    assert m is not None and m.param_value == 3.5, "restart: not the value on disk"
    assert _same_plan(gcs.download_mission(v), first), "restart: not the plan on disk"

    for b in blockers:
        (b / "keep").unlink()
        b.rmdir()
    m = gcs.set_param(v, name, 4.25, REAL32)
    assert m is not None and m.param_value == 4.25
    ack, _ = gcs.upload_mission(v, second)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    stack.autopilot.kill9()
    stack.start_autopilot()
    v.wait_heartbeat(timeout=20)
    m = gcs.read_param(v, name)
    assert m is not None and m.param_value == 4.25
    assert _same_plan(gcs.download_mission(v), second)
    v.close()
    g.close()


def test_param_set_refused_when_the_parameter_directory_does_not_exist(stack_factory, test_dir):
    """`--params` under a regular file (ENOTDIR, also for root): every set is refused with the
    default echoed and the reason given, and an upload with MAV_MISSION_ERROR."""
    plain = test_dir / "plain"
    plain.write_text("")
    stack = stack_factory(speed_factor="5")
    stack.params_file = plain / "params.toml"
    stack.start()
    v = Vehicle(stack.ports.api_remote)
    g = Vehicle(stack.ports.gcs_remote)
    v.wait_heartbeat(timeout=30)
    g.wait_heartbeat(timeout=30)
    g.pump()
    g.texts.clear()
    m = gcs.set_param(v, "MPC_XY_CRUISE", 3.5, REAL32)
    assert m is not None and m.param_value == 5.0, "refused set must echo the default"
    text = _texts(g)
    assert "not saved" in text and "Not a directory" in text, text
    ack, _ = gcs.upload_mission(v, _plan(180))
    assert ack is not None and ack.type == M.MAV_MISSION_ERROR, ack
    got = gcs.download_mission(v)
    assert got is not None and got == []
    v.close()
    g.close()


# -- logs of a killed `airball fly` -----------------------------------------------------------

#: A slow straight creep along north: its reference x grows monotonically, so a CSV row's
#: reference pins down which pose setpoint (and so which sim and wall time) it belongs to.
CREEP_MISSION = """\
name = "creep_x"
description = "Hold 0.5 s, creep 2.4 m north over 120 s (a log-flush test, not a maneuver)"
reproduces = "nothing: a test of the logs of a killed run"
thesis_figures = []
[tolerance]
position_max_m = 0.05
attitude_max_deg = 1.0
settle_s = 0.5
[[segment]]
name = "hold"
duration_s = 0.5
profile = "hold"
[[segment]]
name = "creep"
duration_s = 120.0
profile = "linear"
ramp_s = 0.2
position_ned_m = [2.4, 0.0, 0.0]
"""
#: The runner's flush interval (missions/src/runner/tlog.rs FLUSH_INTERVAL).
FLUSH_S = 0.2
#: Loss bound after a kill [s of wall time]: the flush interval, the runner's 2 ms receive
#: wait, and scheduling delay of three busy processes on two cores (measured worst lag
#: over the runs below; see the module docs).
LOG_LAG_BOUND_S = FLUSH_S + 0.15


def _csv_rows(path: Path):
    """Complete CSV rows as dicts of floats, plus the partial last line (or '')."""
    text = path.read_text()
    lines = text.split("\n")
    partial = lines.pop()           # '' when the file ends with a newline
    if not lines:
        return [], partial
    header = next(csv.reader([lines[0]]))
    rows = []
    for line in lines[1:]:
        vals = next(csv.reader([line]))
        assert len(vals) == len(header), f"short row: {line!r}"
        rows.append({h: float(x) for h, x in zip(header, vals)})
    return rows, partial


def _tlog_messages(path: Path, vehicle_sys):
    """(wall stamp, message) of every message pymavlink reads from the tlog."""
    dialect.load()
    conn = mavutil.mavlink_connection(str(path), dialect="airball")
    out = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            continue
        out.append((m._timestamp, m))
    conn.close()
    return out


def _wall_of_sim(msgs, sim_s, vehicle_sys):
    """Wall time the runner received the first vehicle telemetry stamped at or after `sim_s`."""
    for wall, m in msgs:
        t = getattr(m, "time_boot_ms", None)
        if m.get_srcSystem() == vehicle_sys and t is not None and t * 1e-3 >= sim_s \
                and m.get_type() != "AIRBALL_POSE_SETPOINT":
            return wall
    return None


def test_kill9_airball_fly_logs_read_back_to_the_kill(test_dir, ports):
    """SIGKILL a running `airball fly` mid-mission: its children survive as orphans (stopped
    here by PID), and log.csv and api.tlog read back up to within LOG_LAG_BOUND_S of the kill."""
    rng = random.Random(SEED + 1)
    mission = test_dir / "creep_x.toml"
    mission.write_text(CREEP_MISSION)
    run_dir = test_dir / "run"
    exe = processes.bin_dir() / "airball"
    assert exe.exists(), f"{exe} not built"
    log = open(test_dir / "airball-fly.log", "wb")
    runner = subprocess.Popen(
        [str(exe), "fly", str(mission), "--instance", str(ports.instance), "--out", str(run_dir),
         "--gcs-remote", f"127.0.0.1:{ports.gcs_remote}", "--seed", "3", "-q",
         # Near real time, as in a lab: at `max` the buffers fill and flush every few ms by
         # size alone, which would hide a missing interval flush.
         "--speed-factor", "2"],
        stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        env={**os.environ, "AIRBALL_BIN_DIR": str(processes.bin_dir())})
    kids = set()        # every child ever seen, so that any failure path can stop them
    try:
        csv_path, tlog_path = run_dir / "log.csv", run_dir / "api.tlog"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            kids.update(proctree.children(runner.pid))
            assert runner.poll() is None, (test_dir / "airball-fly.log").read_text()
            if csv_path.exists():
                rows, _ = _csv_rows(csv_path)
                if rows and rows[-1]["t_s"] >= 1.0:
                    break
            time.sleep(0.02)
        else:
            raise AssertionError("the creep was not logged within 120 s")
        # The kill moment: seeded, 0.2-1.2 s of wall time later (into the creep).
        time.sleep(rng.uniform(0.2, 1.2))
        last_kids = proctree.children(runner.pid)
        kids.update(last_kids)
        t_kill = time.time()
        runner.send_signal(signal.SIGKILL)
        runner.wait(5)
    finally:
        if runner.poll() is None:
            runner.kill()
            runner.wait(5)
        log.close()
        # Nothing ties the children to the runner: they are orphans now. Stop them by PID.
        orphans = [k for k in kids if proctree.alive(k)]
        for k in kids:
            assert proctree.kill(k), f"{k} did not stop"
    names = sorted(k.comm for k in last_kids)
    assert names == ["airball-autopil", "airball-sitl"], f"children {names}"
    print(f"\nchildren alive after the runner's SIGKILL: {sorted(k.comm for k in orphans)}")

    # log.csv: every complete line parses; at most the last line is cut; 50 Hz of mission time.
    rows, partial = _csv_rows(csv_path)
    assert len(rows) >= 2
    ts = [r["t_s"] for r in rows]
    assert all(b > a for a, b in zip(ts, ts[1:])), "t_s not increasing"
    assert abs(ts[0]) < 0.05 and max(b - a for a, b in zip(ts, ts[1:])) < 0.05

    # api.tlog: pymavlink reads it to the end; its last record is close to the kill.
    vehicle_sys = 1 + ports.instance
    msgs = _tlog_messages(tlog_path, vehicle_sys)
    assert len(msgs) > 100
    tlog_lag = t_kill - msgs[-1][0]
    assert tlog_lag <= LOG_LAG_BOUND_S, f"tlog ends {tlog_lag:.3f} s before the kill"

    # Which sim time is the last CSV row? Its reference x equals the x of the pose setpoint
    # sent for the same mission time (same function of time, shifted by the mission start).
    sp = [(m.time_boot_ms * 1e-3, m.x) for _, m in msgs
          if m.get_type() == "AIRBALL_POSE_SETPOINT" and m.get_srcSystem() == 255]
    creep = [r for r in rows if r["t_s"] > 0.8]
    assert creep and len(sp) > 10, "kill before the creep: nothing to match"
    offsets = []
    for r in creep[:: max(1, len(creep) // 20)]:
        x = r["ref_x_m"]
        for (s0, x0), (s1, x1) in zip(sp, sp[1:]):
            if x0 <= x <= x1 and x1 > x0:
                offsets.append(s0 + (s1 - s0) * (x - x0) / (x1 - x0) - r["t_s"])
                break
    assert offsets, "no pose setpoint matches the CSV reference"
    offsets.sort()
    t0_sim = offsets[len(offsets) // 2]
    spread = offsets[-1] - offsets[0]
    assert spread < 0.05, f"mission start inconsistent across rows: spread {spread:.3f} s"
    last_row_sim = t0_sim + ts[-1]
    # The truth behind a row reaches the runner just before the autopilot's telemetry for the
    # same instant, so the last row may be newer than any telemetry: then it is as recent as
    # the tlog's end.
    wall = _wall_of_sim(msgs, last_row_sim, vehicle_sys)
    csv_lag = t_kill - (wall if wall is not None else msgs[-1][0])
    last_tel = max((m.time_boot_ms * 1e-3 for _, m in msgs if m.get_srcSystem() == vehicle_sys
                    and getattr(m, "time_boot_ms", None) is not None), default=None)
    print(f"mission start at sim {t0_sim:.3f} s (spread {spread * 1000:.1f} ms over "
          f"{len(offsets)} rows); last row sim {last_row_sim:.3f} s, last telemetry "
          f"{last_tel:.3f} s")
    print(f"kill {len(rows)} rows in; tlog lag {tlog_lag * 1000:.0f} ms, CSV lag "
          f"{csv_lag * 1000:.0f} ms (bound {LOG_LAG_BOUND_S * 1000:.0f} ms), partial line "
          f"{len(partial)} bytes")
    assert csv_lag <= LOG_LAG_BOUND_S, f"log.csv ends {csv_lag:.3f} s before the kill"
