"""Flight cards: every maneuver file flown through both processes over MAVLink.

`airball fly` is the ground station (PX4-style offboard over UDP: arm, climb in OFFBOARD,
AIRBALL_POSE_SETPOINT stream in sim time, NAV_LAND); the simulator's ground-truth stream is
logged beside the reference. This test does not trust the runner's verdict alone: it reads the
run's `log.csv` and re-checks every segment against the tolerances in the mission file itself
(ground truth vs reference, after each segment's settle time).
"""
import csv
import itertools
import math
import subprocess
import tomllib
from pathlib import Path

import pytest

from harness import processes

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


# Flight cards use their own instance pool (21-29) so they never meet the protocol tests' ports.
_instances = itertools.cycle(range(21, 30))


@pytest.mark.parametrize("name", sorted(p.stem for p in MANEUVERS.glob("*.toml")))
def test_maneuver(name, test_dir):
    instance = next(_instances)
    if name in KNOWN_LIMITS:
        pytest.xfail("known limit: flips about a horizontal arm axis (README)")
    path = MANEUVERS / f"{name}.toml"
    mission = tomllib.loads(path.read_text())
    out = test_dir / "run"
    exe = processes.bin_dir() / "airball"
    r = subprocess.run(
        [str(exe), "fly", str(path), "--out", str(out), "--instance", str(instance),
         "--quiet"],
        capture_output=True, text=True, timeout=600)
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
