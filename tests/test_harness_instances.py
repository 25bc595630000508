"""The harness's instance leases (`harness/instances.py`): a port held by another process, or
leased by another test run, is never handed out; a binary that loses a port anyway is started
again elsewhere (`Stack.start`)."""
import socket
import subprocess
import sys
from pathlib import Path

from harness import instances
from harness.processes import Ports
from harness.stack import Stack

TESTS = Path(__file__).resolve().parent


def test_a_held_port_or_a_leased_one_is_never_handed_out():
    # Another process's socket on one port of instance 3 (bound, not locked: not ours).
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", Ports(3).truth_udp))
    try:
        assert instances.try_lease(3) is None
        lease = instances.acquire([3, 4, 5], prefer=3)
        try:
            assert lease.ports.instance != 3
            # A second run on the machine (its own process) cannot lease the same ports.
            other = subprocess.run(
                [sys.executable, "-c",
                 f"import sys; sys.path.insert(0, {str(TESTS)!r}); from harness import instances; "
                 f"print(instances.try_lease({lease.ports.instance}) is None)"],
                capture_output=True, text=True, check=True)
            assert other.stdout.strip() == "True", other.stderr
        finally:
            lease.release()
        again = instances.try_lease(lease.ports.instance)
        assert again is not None, "a released lease is free again"
        again.release()
    finally:
        s.close()


def test_a_stack_that_loses_a_port_starts_again_on_another_instance(tmp_path):
    lease = instances.acquire()
    taken = lease.ports.instance
    # Take the autopilot's API port behind the lease's back, as an outside process would
    # between the check and the bind.
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", lease.ports.api_local))
    stack = Stack(lease.ports, tmp_path, speed_factor="5", lease=lease)
    try:
        stack.start()
        assert stack.ports.instance != taken
        assert stack.autopilot.alive() and stack.sim.alive()
    finally:
        stack.stop()
        s.close()
        lease.release()
