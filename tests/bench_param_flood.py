"""Benchmark (not a test): what a PARAM_SET stream costs the control loop while hovering.

Issue 16: with the parameter file written and fsynced inside the link poll, a 500/s PARAM_SET
stream raised `DL_MISS` 0 → 4 and `POLL_MAX` 0.73 → 1.5 ms while hovering. Since the saves
run on the writer thread (autopilot/src/params/writer.rs) the loop only hands over a snapshot.

Starts `airball-sitl` and `airball-autopilot` at real time (`--speed-factor 1`, so the 4 ms
period is a real deadline), takes off to HOLD, then measures two equally long windows of wall
time: undisturbed, and with PARAM_SETs at `--rate` per second (alternating values of a
parameter that does not change the flight). Reported per window, from the vehicle's own 1 Hz
loop-health NAMED_VALUE_INTs: deadline misses (`DL_MISS` growth), the largest `POLL_MAX`
[µs, wall], file writes (`SAVE_OK` growth, absent on builds before the writer thread), and the
sets sent and acknowledged. Nothing is asserted; timing on a shared machine is a report.

    cargo build --release -p sitl -p autopilot
    AIRBALL_BIN_DIR=$PWD/target/release /work/main/.venv/bin/python tests/bench_param_flood.py
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pymavlink import mavutil  # noqa: E402

from harness import gcs, processes  # noqa: E402
from harness import signing as sg  # noqa: E402
from harness.vehicle import Truth, Vehicle  # noqa: E402

M = mavutil.mavlink
PARAM = "BAT_V_LOAD_DROP"          # battery model figure: no effect on the flight


def fresh(health, name, timeout=5.0):
    """The next report of counter `name` (after now)."""
    health.values.pop(name, None)
    return health.wait(name, lambda _v: True, timeout=timeout)


def window(v, health, seconds, rate):
    """`seconds` of wall time, with PARAM_SETs at `rate`/s when rate > 0."""
    miss0, saves0 = fresh(health, "DL_MISS"), fresh(health, "SAVE_OK")
    health.maxima.pop("POLL_MAX", None)
    sent = acked = 0
    t0 = time.monotonic()
    end = t0 + seconds
    while time.monotonic() < end:
        if rate > 0 and sent < (time.monotonic() - t0) * rate:
            value = 0.1 + 0.1 * (sent % 2)
            v.mav.param_set_send(v.conn.target_system, 1, PARAM.encode(), value,
                                 M.MAV_PARAM_TYPE_REAL32)
            sent += 1
        m = v.conn.recv_match(blocking=True, timeout=0.0005)
        while m is not None:
            v._note(m)
            health.note(m)
            if m.get_type() == "PARAM_VALUE" and gcs.param_id(m) == PARAM:
                acked += 1
            m = v.conn.recv_match(blocking=False)
    miss1, saves1 = fresh(health, "DL_MISS"), fresh(health, "SAVE_OK")
    return {
        "dl_miss": (miss1 or 0) - (miss0 or 0),
        "poll_max_us": health.maxima.get("POLL_MAX"),
        "writes": None if saves0 is None or saves1 is None else saves1 - saves0,
        "sent": sent,
        "acked": acked,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--instance", type=int, default=37, help="ports of this instance (free)")
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each window")
    ap.add_argument("--rate", type=float, default=500.0, help="PARAM_SETs per second")
    args = ap.parse_args()
    ports = processes.Ports(args.instance)
    work = Path(tempfile.mkdtemp(prefix="airball-bench-params-"))
    sim = ap_proc = None
    try:
        sim = processes.start("airball-sitl", ["--instance", args.instance, "--speed-factor", "1"],
                              work, ready_text="listening")
        ap_proc = processes.start(
            "airball-autopilot",
            ["--instance", args.instance, "--params", work / "params.toml",
             "--gcs-remote", f"127.0.0.1:{ports.gcs_remote}"],
            work, ready_text="airball-autopilot")
        v = Vehicle(ports.api_remote)
        truth = Truth(ports.truth_udp)
        v.wait_heartbeat(timeout=30)
        health = sg.Health(v)
        gcs.takeoff_to_hover(v, truth, settle_s=2.0)
        quiet = window(v, health, args.seconds, 0)
        flood = window(v, health, args.seconds, args.rate)
        print(f"binaries: {processes.bin_dir()}  (machine: {os.cpu_count()} CPUs, "
              f"load {os.getloadavg()[0]:.1f})")
        for name, r in (("hover", quiet), (f"hover + PARAM_SET {args.rate:.0f}/s", flood)):
            print(f"{name:28s} DL_MISS +{r['dl_miss']}  POLL_MAX {r['poll_max_us']} us  "
                  f"writes {r['writes']}  sets {r['sent']} acked {r['acked']}")
    finally:
        for p in (ap_proc, sim):
            if p is not None:
                p.stop()


if __name__ == "__main__":
    main()
