"""Flight card: a MAVLink flood on both ports while hovering in real time (issue 6 item 2).

The stack runs at `--speed-factor 1`, so the autopilot's 4 ms control period is a real deadline.
The vehicle takes off and holds position (HOLD); then `harness/flood.py`, a separate process,
sends FLOOD_COUNT pre-encoded datagrams per port with raw `sendto`, paced to at most FLOOD_RATE
per port and second (10 s when the machine lets it reach that rate), to the GCS and the API
port: GCS heartbeats from a foreign system, valid messages the vehicle
ignores, valid COMMAND_LONGs with an unknown id (each costs the vehicle a COMMAND_ACK), frames
with a bad CRC, truncated frames and noise. The autopilot reads at most its ingress budget per
link per poll (256 datagrams / 1 ms); the rest waits in the socket buffer and the kernel drops
what does not fit (`/proc/net/udp`).

What must hold, on the vehicle's own reports and the simulator's ground truth — nothing here
depends on how fast the machine is today:
- the flood was sent: every one of the FLOOD_COUNT datagrams per port left the flooder;
- the vehicle keeps flying: its ground-truth position stays within FLIGHT_TOL_M of the hover
  measured just before the flood. 5 cm is the DESIGN §8 tracking floor; the undisturbed hover
  spreads a few mm, while a starved loop (a tick late by tens of ms at 250 Hz) or a lost
  position estimate shows at once as a drop of decimetres;
- ground truth keeps coming (at least half of its 50 Hz, in vehicle time) and so do the
  HEARTBEATs (1 Hz of vehicle time);
- the flood reached the vehicle and was counted: datagrams read (RX_DGRAM) plus the kernel's
  drops account for at least half of what was sent, and the framing errors in the mix show in
  RX_BAD on both links;
- everything recovers: heartbeats, a PARAM_SET is echoed, a command is acknowledged, OFFBOARD
  is accepted and flown.

The timing figures — CPU per control tick (/proc schedstat), deadline misses (`DL_MISS`)
against the bound the machine explains, the longest link poll, the achieved flood rate — are
measured and printed here (`pytest -s`) but not asserted: they depend on the cores' load and
the hypervisor, not only on the code. `scripts/flood_timing.py` flies the same flood
(`harness/floodcard.py`) and judges them (CPU per tick ≤ 1 ms, misses within the bound); the
README quotes its figures. The flooder and the autopilot are pinned to different CPUs
(AIRBALL_FLOOD_PIN=0: not pinned, flooder at nice 19), as a vehicle keeps network interrupts
off its control core. Time: ~40 s (take-off and hover at real time, ~10 s of flood).
"""
import math
import os
import time

from pymavlink import mavutil

from harness import floodcard, gcs
from harness import signing as sg
from harness.vehicle import Truth, Vehicle

M = mavutil.mavlink
FLOOD_RATE = float(os.environ.get("AIRBALL_FLOOD_RATE", "50000"))   # datagrams/s per port, at most
FLOOD_COUNT = int(FLOOD_RATE * 10)                                  # datagrams per port
FLIGHT_TOL_M = 0.05


def test_flood_while_hovering_real_time(stack_factory):
    stack = stack_factory(speed_factor="1").start()
    sysid = 1 + stack.ports.instance
    v = Vehicle(stack.ports.api_remote)
    g = Vehicle(stack.ports.gcs_remote)
    truth = Truth(stack.ports.truth_udp)
    try:
        v.wait_heartbeat(timeout=30)
        g.wait_heartbeat(timeout=30)
        run = floodcard.fly_flood(stack, v, g, truth, FLOOD_RATE, FLOOD_COUNT)
        print("\n" + floodcard.report(run))
        health, ghealth = run.health, run.ghealth

        assert stack.autopilot.alive() and stack.sim.alive()
        assert run.flood["sent"] == [FLOOD_COUNT, FLOOD_COUNT], \
            f"flooder sent {run.flood['sent']} of {FLOOD_COUNT} per port"
        # Ground truth comes at 50 Hz of vehicle time; the test process may read it late,
        # never lose most of it.
        assert len(run.flood_track) >= 25 * run.sim_span_s, \
            f"ground truth lost: {len(run.flood_track)} samples in {run.sim_span_s:.1f} s"
        assert run.flood_dev_m <= FLIGHT_TOL_M, \
            f"left the hover by {run.flood_dev_m:.3f} m (undisturbed {run.ref_dev_m:.3f} m)"
        # 1 Hz of vehicle time: at least span − 1 in any window (the two ends).
        assert len(run.beats) >= math.floor(run.sim_span_s) - 1, \
            f"{len(run.beats)} HEARTBEATs in {run.sim_span_s:.1f} s of flood"
        received = health.get("RX_DGRAM") + ghealth.get("RX_DGRAM")
        assert received + sum(run.drops.values()) > 0.5 * sum(run.flood["sent"]), \
            "the flood did not reach the vehicle"
        assert health.get("RX_BAD") > 0 and ghealth.get("RX_BAD") > 0, \
            "the flood's bad frames were not counted on both links"

        # Recovery: heartbeats, a parameter round trip, a command, OFFBOARD.
        _, beats = floodcard.track(v, truth, health, floodcard.sim_elapsed(v, 3.0))
        assert len(beats) >= 2, f"{len(beats)} HEARTBEATs in 3 s (vehicle time) after the flood"
        assert gcs.set_param(v, "COM_DISARM_LAND", 2.0, M.MAV_PARAM_TYPE_REAL32) is not None
        v.mav.command_long_send(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        ack = sg.wait_ack(v, M.MAV_CMD_REQUEST_MESSAGE, 30)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        n, e, d = gcs.truth_position(truth)
        for _ in range(20):
            v.send_position_ned(n, e, d)
            v.recv(timeout=0.05)
        assert v.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED, "OFFBOARD refused after the flood"
        # Keep streaming for 2 s of vehicle time (a Python stream at ~20 Hz; the offboard loss
        # timeout is 1 s of vehicle time, and the vehicle runs at real time here).
        end = v.sim_time_s() + 2.0
        guard = time.monotonic() + 120
        while v.sim_time_s() < end and time.monotonic() < guard:
            v.send_position_ned(n, e, d)
            v.recv(timeout=0.05)
        assert v.wait_mode("OFFBOARD", timeout=30)
        assert math.dist(gcs.truth_position(truth), (n, e, d)) <= FLIGHT_TOL_M
    finally:
        truth.close()
        g.close()
        v.close()
