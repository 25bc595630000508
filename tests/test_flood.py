"""Flight card: a MAVLink flood on both ports while hovering in real time (issue 6 item 2).

The stack runs at `--speed-factor 1`, so the autopilot's 4 ms control period is a real deadline.
The vehicle takes off and holds position (HOLD); then `harness/flood.py`, a separate process,
sends pre-encoded datagrams with raw `sendto` at FLOOD_RATE per port to the GCS and the API
port for FLOOD_S seconds: GCS heartbeats from a foreign system, valid messages the vehicle
ignores, valid COMMAND_LONGs with an unknown id (each costs the vehicle a COMMAND_ACK), frames
with a bad CRC, truncated frames and noise. The autopilot reads at most its ingress budget per
link per poll (256 datagrams / 1 ms); the rest waits in the socket buffer and the kernel drops
what does not fit (`/proc/net/udp`).

What must hold, measured on the vehicle's own reports and the simulator's ground truth:
- the flood really ran at ≥ 50,000 datagrams/s in total (measured by the flooder);
- the vehicle keeps flying: its ground-truth position stays within FLIGHT_TOL_M of the hover
  measured just before the flood. 5 cm is the DESIGN §8 tracking floor; the undisturbed hover
  spreads a few mm, while a starved loop (a tick late by tens of ms at 250 Hz) or a lost
  position estimate shows at once as a drop of decimetres;
- the flood cannot starve the loop: the loop thread's CPU time per control tick during the
  flood (from /proc/<pid>/task/<pid>/schedstat) stays under a quarter of the 4 ms period;
- the control loop keeps its deadline whenever it has the CPU: the autopilot's own count
  (NAMED_VALUE_INT `DL_MISS`, ticks whose wall time from sensor frame to actuator reply exceeded
  4 ms) grows during the flood by at most the misses of an equally long undisturbed window,
  plus DEADLINE_SLACK, plus the misses the machine itself explains: every extra second the
  loop thread spent waiting on the run queue (schedstat) can delay at most
  1 / (period − CPU per tick) ticks past their deadline. On an idle 2-core machine the wait
  and the bound are ~0; on a machine shared with compilers the scheduler takes the CPU away
  and no ingress budget can prevent that. A real attacker's CPU is not the vehicle's: the
  flooder and the autopilot are pinned to different CPUs (AIRBALL_FLOOD_PIN=0: not pinned,
  flooder at nice 19). Pinning matters beyond fairness: unpinned, the autopilot missed 20–55
  deadlines per 10 s of flood on this 2-vCPU VM although neither its CPU time nor its
  run-queue wait grew — time lost where its own accounting does not see it (kernel work for
  the flood done on its CPU, hypervisor steal, ~10 % here); pinned apart, the misses stayed
  within the bound below. A real vehicle keeps network interrupts off the control loop's
  core for the same reason;
- HEARTBEATs keep coming at 1 Hz during and after the flood;
- everything recovers: a PARAM_SET is echoed, a command is acknowledged, OFFBOARD is accepted
  and flown.

Numbers (rate, deadline misses, datagrams received/deferred, kernel drops, flight error) are
printed (`pytest -s`). Time: ~40 s (take-off and hover at real time, 10 s of flood).
"""
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from pymavlink import mavutil

from harness import gcs
from harness import signing as sg
from harness.vehicle import Truth, Vehicle

M = mavutil.mavlink
FLOOD_RATE = float(os.environ.get("AIRBALL_FLOOD_RATE", "50000"))   # datagrams/s per port
FLOOD_S = 10.0
MIN_TOTAL_RATE = 50_000.0
FLIGHT_TOL_M = 0.05
DEADLINE_SLACK = 5
PERIOD_S = 0.004
TICKS_PER_S = 250
FLOODER = Path(__file__).resolve().parent / "harness" / "flood.py"


def _track(v, truth, health, seconds):
    """Sample ground truth and the vehicle's messages for `seconds` of wall time (real time:
    speed factor 1). Returns ([(t, n, e, d)], [vehicle time of each HEARTBEAT [s]])."""
    track, beats = [], []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = v.recv(timeout=0.02)
        if m is not None:
            health.note(m)
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                beats.append(v.sim_time_s())
        if truth.pump() and truth.odometry is not None:
            o = truth.odometry
            if not track or o.time_usec > track[-1][0]:
                track.append((o.time_usec, o.x, o.y, o.z))
    return track, beats


def _sched(pid):
    """(CPU time, run-queue wait) of the autopilot's main thread, which runs the control loop
    [s] (/proc/<pid>/task/<pid>/schedstat): the wait is time it was runnable but not running,
    i.e. what the rest of the machine took from it."""
    try:
        run_ns, wait_ns, _ = open(f"/proc/{pid}/task/{pid}/schedstat").read().split()
        return int(run_ns) * 1e-9, int(wait_ns) * 1e-9
    except (OSError, ValueError):
        return 0.0, 0.0


def _mean(track):
    n = len(track)
    return tuple(sum(p[i] for p in track) / n for i in (1, 2, 3))


def _max_dev(track, ref):
    return max(math.dist(p[1:], ref) for p in track)


def _dl_miss(health, v, timeout=5.0):
    """A fresh DL_MISS report (the next one after now)."""
    health.values.pop("DL_MISS", None)
    return health.wait("DL_MISS", lambda n: True, timeout=timeout)


def test_flood_while_hovering_real_time(stack_factory):
    stack = stack_factory(speed_factor="1").start()
    sysid = 1 + stack.ports.instance
    v = Vehicle(stack.ports.api_remote)
    g = Vehicle(stack.ports.gcs_remote)
    truth = Truth(stack.ports.truth_udp)
    flooder = None
    try:
        v.wait_heartbeat(timeout=30)
        g.wait_heartbeat(timeout=30)
        health, ghealth = sg.Health(v), sg.Health(g)
        gcs.takeoff_to_hover(v, truth, settle_s=2.0)
        assert v.wait_mode("HOLD", timeout=10)

        # Undisturbed reference: as long as the flood.
        pid = stack.autopilot.popen.pid
        miss0 = _dl_miss(health, v)
        health.maxima.clear()
        s0 = _sched(pid)
        ref_track, _ = _track(v, truth, health, FLOOD_S)
        s1 = _sched(pid)
        miss1 = _dl_miss(health, v)
        ref_poll_max = health.maxima.get("POLL_MAX", 0)
        health.maxima.clear()
        ref = _mean(ref_track)
        ref_dev = _max_dev(ref_track, ref)

        cpus = sorted(os.sched_getaffinity(0))
        pin = os.environ.get("AIRBALL_FLOOD_PIN", "1") == "1" and len(cpus) >= 2
        if pin:
            os.sched_setaffinity(pid, {cpus[-1]})
        flooder = subprocess.Popen(
            [sys.executable, str(FLOODER), "--ports",
             f"{stack.ports.gcs_local},{stack.ports.api_local}", "--rate", str(FLOOD_RATE),
             "--seconds", str(FLOOD_S), "--target", str(sysid)]
            + (["--cpu", str(cpus[0])] if pin else []),
            stdout=subprocess.PIPE, text=True)
        assert json.loads(flooder.stdout.readline()).get("ready"), "flooder did not start"
        drops0 = sg.udp_sockets([stack.ports.gcs_local, stack.ports.api_local])
        s2 = _sched(pid)
        sim0 = v.sim_time_s()
        flood_track, beats = _track(v, truth, health, FLOOD_S)
        sim_span = v.sim_time_s() - sim0
        s3 = _sched(pid)
        out, _ = flooder.communicate(timeout=30)
        flooder = None
        result = json.loads(out.strip().splitlines()[-1])
        drops1 = sg.udp_sockets([stack.ports.gcs_local, stack.ports.api_local])
        miss2 = _dl_miss(health, v)
        flood_poll_max = health.maxima.get("POLL_MAX", 0)
        ghealth.pump(1.5)
        health.pump(0.1)

        total_rate = sum(result["rate_per_port"])
        drops = {p: sum(d for _, d in drops1[p]) - sum(d for _, d in drops0[p]) for p in drops1}
        flood_dev = _max_dev(flood_track, ref)
        print(f"\nflood: {result['sent']} datagrams in {result['elapsed_s']:.2f} s = "
              f"{[round(r) for r in result['rate_per_port']]}/s per port "
              f"({total_rate:.0f}/s total), send errors {result['errors']}")
        print(f"deadline misses: {miss1 - miss0} in {FLOOD_S:.0f} s undisturbed, "
              f"{miss2 - miss1} during the flood (total since boot {miss2}); longest link poll "
              f"{ref_poll_max} µs undisturbed, {flood_poll_max} µs during the flood")
        print(f"autopilot loop thread: CPU {s1[0] - s0[0]:.2f} s undisturbed, "
              f"{s3[0] - s2[0]:.2f} s during the flood (per {FLOOD_S:.0f} s); waited for a CPU "
              f"{s1[1] - s0[1]:.2f} s undisturbed, {s3[1] - s2[1]:.2f} s during the flood")
        print(f"GCS link: received {ghealth.get('RX_DGRAM')} datagrams, deferred polls "
              f"{ghealth.get('RX_DEFER')}, framing errors {ghealth.get('RX_BAD')}, "
              f"shed {ghealth.get('RX_SHED')}; kernel drops {drops[stack.ports.gcs_local]}")
        print(f"API link: received {health.get('RX_DGRAM')} datagrams, deferred polls "
              f"{health.get('RX_DEFER')}, framing errors {health.get('RX_BAD')}, "
              f"shed {health.get('RX_SHED')}; kernel drops {drops[stack.ports.api_local]}")
        print(f"flight: max deviation from the hover {1000 * ref_dev:.1f} mm undisturbed, "
              f"{1000 * flood_dev:.1f} mm during the flood; "
              f"{len(beats)} HEARTBEATs in {sim_span:.1f} s (vehicle time) of flood")

        assert stack.autopilot.alive() and stack.sim.alive()
        assert total_rate >= MIN_TOTAL_RATE, f"flood only {total_rate:.0f} datagrams/s"
        # Ground truth comes at 50 Hz; the test process may read it late, never lose most of it.
        assert len(flood_track) > 25 * FLOOD_S, "ground truth lost during the flood"
        assert flood_dev <= FLIGHT_TOL_M, \
            f"left the hover by {flood_dev:.3f} m (undisturbed {ref_dev:.3f} m)"
        cpu_per_tick = (s3[0] - s2[0]) / (FLOOD_S * TICKS_PER_S)
        assert cpu_per_tick <= PERIOD_S / 4, \
            f"the loop used {1000 * cpu_per_tick:.2f} ms of CPU per 4 ms tick during the flood"
        extra_wait = max(0.0, (s3[1] - s2[1]) - (s1[1] - s0[1]))
        explained = int(extra_wait / (PERIOD_S - cpu_per_tick))
        allowed = (miss1 - miss0) + DEADLINE_SLACK + explained
        print(f"deadline bound: {miss1 - miss0} undisturbed + {DEADLINE_SLACK} + {explained} "
              f"explained by {extra_wait:.2f} s of extra run-queue wait = {allowed}; "
              f"CPU per tick {1000 * cpu_per_tick:.3f} ms")
        assert miss2 - miss1 <= allowed, \
            f"{miss2 - miss1} deadline misses in the flood, bound {allowed}"
        # 1 Hz of vehicle time: at least span − 1 in any window (the two ends).
        assert len(beats) >= math.floor(sim_span) - 1, \
            f"{len(beats)} HEARTBEATs in {sim_span:.1f} s of flood"
        assert health.get("RX_DGRAM") + ghealth.get("RX_DGRAM") > 0.5 * sum(result["sent"]) \
            or sum(drops.values()) > 0, "the flood did not reach the vehicle"

        # Recovery: heartbeats, a parameter round trip, a command, OFFBOARD.
        _, beats = _track(v, truth, health, 3.0)
        assert len(beats) >= 2, f"{len(beats)} HEARTBEATs in 3 s after the flood"
        assert gcs.set_param(v, "COM_DISARM_LAND", 2.0, M.MAV_PARAM_TYPE_REAL32) is not None
        v.mav.command_long_send(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        ack = sg.wait_ack(v, M.MAV_CMD_REQUEST_MESSAGE, 3)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        n, e, d = gcs.truth_position(truth)
        for _ in range(20):
            v.send_position_ned(n, e, d)
            v.recv(timeout=0.05)
        assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED, "OFFBOARD refused after the flood"
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            v.send_position_ned(n, e, d)
            v.recv(timeout=0.05)
        assert v.wait_mode("OFFBOARD", timeout=3)
        assert math.dist(gcs.truth_position(truth), (n, e, d)) <= FLIGHT_TOL_M
    finally:
        if flooder is not None:
            flooder.kill()
            flooder.wait(5)
        truth.close()
        g.close()
        v.close()
