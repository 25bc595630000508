"""Card: what the two processes expose (issue 16).

- Every socket airball-sitl and airball-autopilot open is bound to loopback by default: read
  from /proc/net/{udp,udp6,tcp,tcp6} for the inodes of the process's own socket descriptors
  (/proc/PID/fd), so a socket opened on 0.0.0.0 (the ground-truth socket on main was) fails.
- A simulator started without --allow-failure-injection answers MAV_CMD_INJECT_FAILURE on its
  ground-truth socket with DENIED, applies nothing, logs it and counts it in its summary.
"""
import os
import socket
import struct

from harness import faults, processes
from harness.vehicle import Truth


def _socket_inodes(pid):
    inodes = set()
    fd_dir = f"/proc/{pid}/fd"
    for fd in os.listdir(fd_dir):
        try:
            target = os.readlink(os.path.join(fd_dir, fd))
        except OSError:
            continue  # closed meanwhile
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    return inodes


def _decode(hex_addr):
    ip_hex, port_hex = hex_addr.split(":")
    raw = bytes.fromhex(ip_hex)
    if len(raw) == 4:
        ip = socket.inet_ntop(socket.AF_INET, struct.pack("<I", int(ip_hex, 16)))
    else:
        words = struct.unpack("<4I", raw)
        ip = socket.inet_ntop(socket.AF_INET6, struct.pack(">4I", *words))
    return ip, int(port_hex, 16)


def _local_addresses(pid):
    """(protocol, ip, port) of every UDP and TCP socket process `pid` holds."""
    mine = _socket_inodes(pid)
    found = []
    for proto in ("udp", "udp6", "tcp", "tcp6"):
        with open(f"/proc/net/{proto}") as f:
            next(f)
            for line in f:
                cols = line.split()
                if cols[9] in mine:
                    found.append((proto, *_decode(cols[1])))
    return found


def _is_loopback(ip):
    return ip.startswith("127.") or ip in ("::1", "::ffff:127.0.0.1")


def _unflagged_stack(stack_factory):
    stack = stack_factory(speed_factor="5")
    stack.sim = processes.start(
        "airball-sitl", ["--instance", stack.ports.instance, "--speed-factor", "5"],
        stack.dir, ready_text="listening", failure_injection=False)
    stack.start_autopilot()
    return stack


def test_every_socket_of_both_processes_is_bound_to_loopback(stack_factory):
    stack = _unflagged_stack(stack_factory)
    truth = Truth(stack.ports.truth_udp)
    try:
        truth.wait()  # the autopilot is connected and the truth socket is sending
        for proc in (stack.sim, stack.autopilot):
            addrs = _local_addresses(proc.popen.pid)
            print(proc.name, addrs)
            udp = [a for a in addrs if a[0].startswith("udp")]
            assert udp, f"{proc.name}: no UDP socket found: {addrs}"
            bad = [a for a in addrs if not _is_loopback(a[1])]
            assert not bad, f"{proc.name} has sockets off loopback: {bad}"
        # The simulator's truth socket is the one sending to us: its source is in that list.
        sim_udp = {(ip, port) for proto, ip, port in _local_addresses(stack.sim.popen.pid)
                   if proto.startswith("udp")}
        assert len(sim_udp) >= 1
    finally:
        truth.close()


def test_simulator_without_the_flag_denies_injection_on_the_truth_socket(stack_factory):
    stack = _unflagged_stack(stack_factory)
    truth = Truth(stack.ports.truth_udp)
    try:
        result, _ = faults.inject(truth, faults.MOTOR, faults.OFF, 2)
        assert result == faults.M.MAV_RESULT_DENIED, f"result {result}"
        # A second one, of another kind, is denied as well and counted.
        result, _ = faults.inject(truth, faults.VIO, faults.OFF)
        assert result == faults.M.MAV_RESULT_DENIED, f"result {result}"
    finally:
        truth.close()
    assert stack.sim.stop() == 0
    log = stack.sim.log_text()
    assert "--allow-failure-injection" in log, log
    assert "failure injections denied 2" in log, log


def test_flagged_simulator_accepts_injection_from_loopback(stack_factory):
    stack = stack_factory(speed_factor="5").start()  # harness default: with the flag
    truth = Truth(stack.ports.truth_udp)
    try:
        result, _ = faults.inject(truth, faults.VIO, faults.OFF)
        assert result == faults.M.MAV_RESULT_ACCEPTED, f"result {result}"
        result, _ = faults.inject(truth, faults.VIO, faults.OK)
        assert result == faults.M.MAV_RESULT_ACCEPTED, f"result {result}"
    finally:
        truth.close()
    assert "failure injection allowed from loopback" in stack.sim.log_text()
