"""Flight cards: every maneuver file flown through both processes over MAVLink.

`airball fly` is the ground station (PX4-style offboard over UDP: arm, climb in OFFBOARD,
AIRBALL_POSE_SETPOINT stream in sim time, NAV_LAND); the simulator's ground-truth stream is
logged beside the reference. This test does not trust the runner's verdict alone: it reads the
run's `log.csv` and re-checks every segment against the tolerances in the mission file itself
(ground truth vs reference, after each segment's settle time).
"""
import csv
import math
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from harness import instances, processes
from harness.stack import lease_instance

MANEUVERS = Path(__file__).resolve().parents[1] / "missions" / "maneuvers"
# Maneuvers known not to meet their file's tolerance (README, Known limits): none today.
KNOWN_LIMITS: set = set()


def segments(mission):
    """(start, end, settle, pos_max, att_max) per segment, from the file."""
    top = mission.get("tolerance", {})
    out, t = [], 0.0
    for seg in mission["segment"]:
        tol = {**top, **seg.get("tolerance", {})}
        d = seg["duration_s"]
        out.append((t, t + d, tol.get("settle_s", 0.0), tol["position_max_m"], tol["attitude_max_deg"]))
        t += d
    return out


def quat_angle_deg(a, b):
    d = abs(sum(x * y for x, y in zip(a, b)))
    return math.degrees(2.0 * math.acos(min(1.0, d)))


def check_log(log_path, mission):
    segs = segments(mission)
    worst = [[0.0, 0.0, 0] for _ in segs]
    with open(log_path, newline="") as f:
        for row in csv.DictReader(f):
            t = float(row["t_s"])
            for i, (t0, t1, settle, _, _) in enumerate(segs):
                if t0 + settle <= t < t1 or (i == len(segs) - 1 and t0 + settle <= t <= t1):
                    ref = [float(row[k]) for k in ("ref_x_m", "ref_y_m", "ref_z_m")]
                    pos = [float(row[k]) for k in ("x_m", "y_m", "z_m")]
                    qr = [float(row[k]) for k in ("ref_qw", "ref_qx", "ref_qy", "ref_qz")]
                    q = [float(row[k]) for k in ("qw", "qx", "qy", "qz")]
                    ep = math.dist(ref, pos)
                    ea = quat_angle_deg(qr, q)
                    w = worst[i]
                    w[0], w[1], w[2] = max(w[0], ep), max(w[1], ea), w[2] + 1
                    break
    return segs, worst


# The simulator's sensor-noise seed each card flies, chosen here rather than left to the
# binary's default: the same seed gives the same noise draws, and a card's verdict is about that
# seed. 0: the seed the cards flew (as the simulator's default) when the README's MAVLink
# figures were measured, now passed explicitly so that a changed default cannot move them.
#
# Same seed is not yet same flight over MAVLink: `airball fly` is outside the autopilot's
# lockstep, and the sim-time gate only keeps the vehicle within 30 ms of its setpoint stream, so
# the sim time at which each setpoint and command reaches the autopilot (and with it the arming
# time and the mission start t0) follows this machine's scheduling. Measured on the 2-vCPU VM
# with two nice-19 busy loops, flips_x, 12 runs per seed: t0 8.69–10.44 s, flip-segment maximum
# 10.5–11.6 mm (seed 0), 10.2–11.2 mm (seed 7), 9.9–11.4 mm (seed 11), none near the 0.10 m
# tolerance. A bit-identical flight needs a strict gate (the simulator stops at each setpoint
# time until the station has seen that tick's telemetry and sent the next setpoint) and engage
# commands timed on that grid.
SEED = 0
# Starts of `airball fly` that may each lose a port to an outside process before giving up.
_FLY_ATTEMPTS = 4


def fly(path, out, seed):
    """`airball fly` on a leased instance (conftest: ports nobody else holds), its GCS link on
    the instance's own 14450+i instead of QGroundControl's 14550; started again on another
    instance when a port was taken after the lease's check. Returns the CompletedProcess."""
    exe = processes.bin_dir() / "airball"
    for attempt in range(_FLY_ATTEMPTS):
        shutil.rmtree(out, ignore_errors=True)
        lease = lease_instance()
        try:
            r = subprocess.run(
                [str(exe), "fly", str(path), "--out", str(out),
                 "--instance", str(lease.ports.instance), "--seed", str(seed),
                 "--gcs-remote", f"127.0.0.1:{lease.ports.gcs_remote}", "--quiet"],
                capture_output=True, text=True, timeout=600)   # hang guard only
        finally:
            lease.release()
        if r.returncode == 0 or attempt + 1 == _FLY_ATTEMPTS \
                or not instances.bind_failure(r.stdout + r.stderr + _logs(out)):
            return r


def _logs(out):
    return "".join(p.read_text(errors="replace") for p in Path(out).glob("*.log")) \
        if Path(out).is_dir() else ""


@pytest.mark.parametrize("name", sorted(p.stem for p in MANEUVERS.glob("*.toml")))
def test_maneuver(name, test_dir):
    if name in KNOWN_LIMITS:
        pytest.xfail("known limit: flips about a horizontal arm axis (README)")
    path = MANEUVERS / f"{name}.toml"
    mission = tomllib.loads(path.read_text())
    out = test_dir / "run"
    r = fly(path, out, SEED)
    print(r.stdout[-3000:])
    assert r.returncode == 0, f"airball fly exited {r.returncode}:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    segs, worst = check_log(out / "log.csv", mission)
    for i, ((t0, t1, settle, pos_max, att_max), (ep, ea, n)) in enumerate(zip(segs, worst)):
        # Rows come at 50 Hz of sim time; a segment checked for s seconds has ~50·s rows.
        assert n >= 0.8 * 50 * (t1 - t0 - settle), f"segment {i}: only {n} samples logged"
        assert ep < pos_max, f"segment {i}: position error {ep * 1e3:.1f} mm ≥ {pos_max * 1e3:.0f} mm"
        assert ea < att_max, f"segment {i}: attitude error {ea:.2f}° ≥ {att_max}°"
    # The .tlog is a real MAVLink log pymavlink reads.
    from pymavlink import mavutil
    from harness import dialect
    dialect.load()
    mlog = mavutil.mavlink_connection(str(out / "api.tlog"), dialect="airball")
    kinds = set()
    for _ in range(5000):
        m = mlog.recv_match()
        if m is None:
            break
        kinds.add(m.get_type())
    assert {"HEARTBEAT", "AIRBALL_POSE_SETPOINT", "LOCAL_POSITION_NED"} <= kinds, kinds
