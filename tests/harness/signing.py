"""Helpers for the link-security and flood tests: MAVLink 2 signing as pymavlink does it, the
autopilot's loop-health NAMED_VALUE_INTs, bound addresses and kernel drops from /proc/net/udp.

Signing follows mavlink.io "Message Signing" through pymavlink's own implementation
(`mavutil.setup_signing`, `MAVLink.check_signature`), the interop reference for the vehicle.
"""
import hashlib
import socket
import struct
import time

from pymavlink import mavutil

M = mavutil.mavlink
#: Signing epoch, 2015-01-01 00:00:00 UTC [s since 1970].
EPOCH_UNIX_S = 1420070400


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy's `signing setup <passphrase>` derives (SHA-256)."""
    return hashlib.sha256(passphrase.encode()).digest()


def now_timestamp() -> int:
    """Signing timestamp of the wall clock [10 µs ticks since 2015]."""
    return int((time.time() - EPOCH_UNIX_S) * 100_000)


def send_setup_signing(v, key: bytes, initial_timestamp=None):
    """SETUP_SIGNING to the vehicle over `v`'s link (signed only if `v` already signs)."""
    ts = now_timestamp() if initial_timestamp is None else initial_timestamp
    v.mav.setup_signing_send(v.conn.target_system, 1, list(key), ts)


def sign_with(v, key: bytes, link_id=None):
    """Sign everything `v` sends with `key` and verify what it receives (no unsigned fallback)."""
    v.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=link_id)


def stop_signing(v):
    v.conn.disable_signing()


def trailer(m):
    """(link_id, timestamp) of a received signed message, or None for an unsigned one."""
    buf = bytes(m.get_msgbuf())
    if not buf or buf[0] != 0xFD or not buf[2] & 0x01:
        return None
    link_id = buf[-13]
    ts = int.from_bytes(buf[-12:-6], "little")
    return link_id, ts


def is_signed_frame(m) -> bool:
    return trailer(m) is not None


class Health:
    """Latest loop-health NAMED_VALUE_INTs of one link, read through a harness Vehicle."""

    def __init__(self, v):
        self.v = v
        self.values = {}
        self.maxima = {}
        self.texts = []

    def note(self, m):
        if m is None:
            return
        t = m.get_type()
        if t == "NAMED_VALUE_INT" and m.get_srcComponent() == 1:
            name = m.name if isinstance(m.name, str) else m.name.decode("ascii", "replace")
            name = name.rstrip("\x00")
            self.values[name] = m.value
            self.maxima[name] = max(m.value, self.maxima.get(name, m.value))
        elif t == "STATUSTEXT":
            self.texts.append(m.text)

    def pump(self, seconds=0.0):
        """Read everything for `seconds` of wall time (at least one drain)."""
        end = time.monotonic() + seconds
        while True:
            m = self.v.recv(timeout=max(0.01, end - time.monotonic()))
            self.note(m)
            if time.monotonic() >= end:
                return self

    def wait(self, name, predicate, timeout=10.0):
        """Read until the counter `name` satisfies `predicate`; returns its value or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.note(self.v.recv(timeout=0.5))
            if name in self.values and predicate(self.values[name]):
                return self.values[name]
        return None

    def get(self, name, default=0):
        return self.values.get(name, default)


def udp_sockets(ports):
    """{port: [(local ip, drops), ...]} of the bound UDP sockets on `ports`, from /proc/net/udp
    (local address little-endian hex; the last column counts datagrams the kernel dropped
    because the socket buffer was full)."""
    want = set(ports)
    out = {p: [] for p in ports}
    for path in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = open(path).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            local_hex, port_hex = f[1].split(":")
            port = int(port_hex, 16)
            if port not in want:
                continue
            if len(local_hex) == 8:
                ip = socket.inet_ntoa(struct.pack("<I", int(local_hex, 16)))
            else:
                ip = "v6:" + local_hex
            out[port].append((ip, int(f[-1])))
    return out


def wait_ack(v, command, timeout, health=None):
    """The COMMAND_ACK for `command` within `timeout` [s of wall time], or None. Everything else
    read meanwhile goes to `health` (a `Health` of the same link), so no counter or text is
    lost while waiting."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = v.recv(timeout=max(0.01, deadline - time.monotonic()))
        if m is None:
            continue
        if health is not None:
            health.note(m)
        if m.get_type() == "COMMAND_ACK" and m.command == command:
            return m
    return None
