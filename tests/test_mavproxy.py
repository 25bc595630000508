"""Flight card: MAVProxy. Headless MAVProxy on the GCS link flies the vehicle like PX4 SITL.

MAVProxy 1.8 (`--daemon`, `--master udpin:` on the instance's GCS remote port) downloads the
parameters (MAVFTP first, NAKed, then PARAM_REQUEST_LIST), sets one, arms (`arm throttle`),
takes off (`takeoff <AMSL>`: PX4 semantics of NAV_TAKEOFF p7), switches to OFFBOARD (`long DO_SET_MODE 1 6 0`) with a
streamed local-NED position setpoint, lands (`long NAV_LAND`) and is auto-disarmed. The card runs
inside MAVProxy as a module (harness/mp_flightcard.py), so every command goes through
MAVProxy's own command parser and link; this test watches ground truth independently.

Tolerances (ground truth, as in test_mavsdk.py): take-off height and offboard target within
0.10 m (PX4's own take-off acceptance is 0.3 m; DESIGN §8 floor 5 cm), landed within 0.10 m
of the arming height.
"""
import math
import subprocess
import time

import pytest

from harness import gcs, mavproxy

HEIGHT_M = 2.0
DELTA_NED = (1.0, 0.5, -0.5)
TOL_M = 0.10
PARAM = ("NAV_ACC_RAD", 0.25)        # default 0.2


@pytest.fixture
def stack(stack_factory):
    """At 2× real time: MAVProxy is one Python process parsing the GCS link's full PX4 SITL
    telemetry (50 Hz attitude and position); at 5× on a loaded 2-core machine its socket
    buffer overflows and it misses messages (seen: a lost COMMAND_ACK)."""
    return stack_factory(speed_factor="2").start()


def test_mavproxy_flight_card(stack, truth, test_dir):
    # Not a skip: tests/requirements.txt installs MAVProxy, and a missing client must show.
    assert mavproxy.script() is not None, "mavproxy.py not next to the test interpreter"
    truth.wait()
    ground_up = gcs.altitude_up(truth)
    card = dict(height_m=HEIGHT_M, offboard_delta_ned=list(DELTA_NED), param_name=PARAM[0],
                param_value=PARAM[1], step_timeout_s=30.0)
    proc, events_path = mavproxy.start(f"udpin:127.0.0.1:{stack.ports.gcs_remote}", test_dir,
                                       card)
    seen = {}           # event name → (event, truth position, truth time) when first seen
    try:
        deadline = time.monotonic() + 120
        n_read = 0
        while time.monotonic() < deadline and proc.alive():
            truth.pump(timeout=0.02)
            evs = mavproxy.read_events(events_path)
            for ev in evs[n_read:]:
                seen.setdefault(ev["event"], (ev, truth.position(), gcs.truth_time_s(truth)))
            n_read = len(evs)
            if "finished" in seen:
                break
        try:
            proc.popen.wait(timeout=5)       # the module stops MAVProxy itself ...
        except subprocess.TimeoutExpired:
            pass                             # ... but its shutdown sometimes hangs in a
                                             # multiprocessing finalizer: stop() below ends it.
    finally:
        proc.stop()
    events = mavproxy.read_events(events_path)
    log = proc.log_text()
    assert "finished" in seen, f"card did not finish; last events {events[-5:]}\n{log[-3000:]}"
    fin = seen["finished"][0]
    assert fin["ok"], f"card failed: {fin['why']}; last events {events[-8:]}"

    # Parameters: the whole table arrived and MAVProxy decoded PX4's bytewise integers.
    params = seen["params"][0]
    assert params["count"] == params["param_count"] > 20
    assert params["SYS_AUTOSTART"] == 52000
    assert math.isclose(params["MIS_TAKEOFF_ALT"], 2.5, rel_tol=1e-6)
    assert seen["param_set"][0]["value"] == pytest.approx(PARAM[1])
    assert PARAM[0] in stack.params_file.read_text(), "param set not persisted"

    # Every command MAVProxy sent was acknowledged ACCEPTED (MAV_RESULT 0).
    acks = [(e["command"], e["result"]) for e in events if e["event"] == "ack"]
    for command in (400, 22, 176):                    # ARM_DISARM, NAV_TAKEOFF, DO_SET_MODE
        assert (command, 0) in acks, f"no ACCEPTED ACK for {command}: {acks}"
    assert all(result == 0 for command, result in acks if command in (400, 22, 176)), acks

    # Ground truth at each milestone.
    _, hover_pos, _ = seen["hover"]
    assert abs(-hover_pos[2] - (ground_up + HEIGHT_M)) < TOL_M, f"hover at {hover_pos}"
    ev, reached_pos, _ = seen["offboard_reached"]
    goal = [h + d for h, d in zip(seen["hover"][0]["local"], DELTA_NED)]
    assert math.dist(reached_pos, goal) < TOL_M, f"offboard: truth {reached_pos}, goal {goal}"
    _, landed_pos, t_disarm = seen["disarmed"]
    assert abs(-landed_pos[2] - ground_up) < TOL_M, f"disarmed at {landed_pos}, not landed"
    assert math.dist(landed_pos[:2], goal[:2]) < 0.3, "drifted while landing"
    # LAND → disarmed: descent (2.5 m at 0.7 m/s) + COM_DISARM_LAND 2 s, bounded by 15 s.
    assert t_disarm - seen["landing"][2] < 15.0
    assert stack.autopilot.alive()
    assert "Detected vehicle" in log or "online system" in log
