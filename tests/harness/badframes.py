"""Malformed MAVLink datagrams for robustness tests, built from real frames.

Each corruption starts from a *dangerous* valid frame (a forced disarm, a flight termination):
if the autopilot ever acted on a corrupted copy, a hovering vehicle would fall, and ground
truth shows it. Frames are packed with the generated Air-Ball dialect (pymavlink), so the
valid originals are exactly what a client sends.

Serialization reference: https://mavlink.io/en/guide/serialization.html (v2 header: STX 0xFD,
len, incompat_flags, compat_flags, seq, sysid, compid, msgid[3]; CRC-16/MCRF4XX over the bytes
after STX plus CRC_EXTRA; 13-byte signature when incompat bit 0 is set).
"""
import random
import socket
import struct

from pymavlink.generator.mavcrc import x25crc

from . import dialect

FORCE_DISARM_MAGIC = 21196


def encoder(src_system=255, src_component=190):
    mod = dialect.load()
    return mod, mod.MAVLink(None, srcSystem=src_system, srcComponent=src_component)


def dangerous_frames(target_system: int):
    """Valid v2 frames a vehicle in the air must only ever obey when they are intact."""
    mod, enc = encoder()
    M = mod
    msgs = [
        enc.command_long_encode(target_system, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                0, FORCE_DISARM_MAGIC, 0, 0, 0, 0, 0),
        enc.command_long_encode(target_system, 1, M.MAV_CMD_DO_FLIGHTTERMINATION, 0,
                                1, 0, 0, 0, 0, 0, 0),
        enc.command_int_encode(target_system, 1, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0,
                               0, FORCE_DISARM_MAGIC, 0, 0, 0, 0, 0),
    ]
    return [bytes(m.pack(enc)) for m in msgs], [bytes(m.pack(enc, force_mavlink1=True))
                                                for m in msgs]


def protocol_frames(target_system: int, hover_ned, yaw: float):
    """Valid v2 and v1 frames of the protocol messages that change state when obeyed: a
    parameter write (MIS_TAKEOFF_ALT 40 m; COM_OBL_RC_ACT 6 = terminate on offboard loss), a
    mission clear and an empty upload, setpoints 2 m away and a 90° roll, a mode change to
    LAND. Corrupted copies of these must change nothing (ids above 255 have no v1 form)."""
    import math
    import struct as st
    mod, enc = encoder()
    n, e, d = hover_ned
    terminate = st.unpack("<f", st.pack("<i", 6))[0]     # bytewise INT32, as QGC sends it
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    c45 = math.cos(math.pi / 4)
    roll90 = [cy * c45, cy * c45, sy * c45, sy * c45]
    msgs = [
        enc.param_set_encode(target_system, 1, b"MIS_TAKEOFF_ALT", 40.0,
                             mod.MAV_PARAM_TYPE_REAL32),
        enc.param_set_encode(target_system, 1, b"COM_OBL_RC_ACT", terminate,
                             mod.MAV_PARAM_TYPE_INT32),
        enc.mission_clear_all_encode(target_system, 1, 0),
        enc.mission_count_encode(target_system, 1, 0, 0),
        enc.set_position_target_local_ned_encode(0, target_system, 1, 1, 3576, n, e, d - 2.0,
                                                 0, 0, 0, 0, 0, 0, 0, 0),
        enc.set_attitude_target_encode(0, target_system, 1, 7 | 64, roll90, 0, 0, 0, 0,
                                       [0, 0, 0]),
        enc.airball_pose_setpoint_encode(0, target_system, 1, 0, n + 2.0, e, d, 0, 0, 0,
                                         0, 0, 0, [cy, 0, 0, sy], 0, 0, 0),
        enc.command_long_encode(target_system, 1, mod.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6,
                                0, 0, 0, 0),
    ]
    v2 = [bytes(m.pack(enc)) for m in msgs]
    v1 = [bytes(m.pack(enc, force_mavlink1=True)) for m in msgs if m.id < 256]
    return v2, v1


def crc_extra(msg_id: int) -> int:
    mod = dialect.load()
    return mod.mavlink_map[msg_id].crc_extra


def reframe_v2(frame: bytes, incompat: int, signature: bytes = b"") -> bytes:
    """The same v2 frame with other incompat flags and a *correct* CRC (+ a signature)."""
    assert frame[0] == 0xFD
    n = frame[1]
    header = bytearray(frame[1:10])
    header[1] = incompat
    payload = frame[10:10 + n]
    msg_id = header[6] | header[7] << 8 | header[8] << 16
    crc = x25crc(bytes(header) + payload)
    crc.accumulate(bytes([crc_extra(msg_id)]))
    return b"\xfd" + bytes(header) + payload + struct.pack("<H", crc.crc) + signature


def retrim_v2(frame: bytes, n: int) -> bytes:
    """The v2 frame with its payload cut to `n` bytes and a correct CRC: legal on the wire
    (MAVLink 2 trims trailing zeros), and the receiver zero-extends it, so every field past
    byte `n` reads as 0."""
    assert frame[0] == 0xFD
    header = bytearray(frame[1:10])
    header[0] = n
    payload = frame[10:10 + n]
    msg_id = header[6] | header[7] << 8 | header[8] << 16
    crc = x25crc(bytes(header) + payload)
    crc.accumulate(bytes([crc_extra(msg_id)]))
    return b"\xfd" + bytes(header) + payload + struct.pack("<H", crc.crc)


def corruptions(valid_v2, valid_v1, seed=1):
    """(label, datagram) pairs: truncations, bad CRCs, lying lengths, flag abuse, noise."""
    rng = random.Random(seed)
    out = []
    for f in valid_v2 + valid_v1:
        for k in range(1, len(f)):
            out.append(("truncated", f[:k]))
        bad = bytearray(f)
        bad[-1] ^= 0xFF
        out.append(("bad_crc", bytes(bad)))
        bad = bytearray(f)
        bad[-2] ^= 0x01
        out.append(("bad_crc", bytes(bad)))
        hdr = 10 if f[0] == 0xFD else 6
        for i in range(hdr, len(f) - 2):
            bad = bytearray(f)
            bad[i] ^= 1 << rng.randrange(8)
            out.append(("payload_bitflip", bytes(bad)))
        for delta in (-1, 1, 100):
            bad = bytearray(f)
            bad[1] = (bad[1] + delta) % 256
            out.append(("length_lie", bytes(bad)))
        # Frame followed by junk / preceded by junk in one datagram (CRC broken by the junk).
        out.append(("tail_junk", f[:-2] + bytes(rng.randrange(256) for _ in range(7))))
    for f in valid_v2:
        # Correct CRC but an incompatibility flag this library does not know: must be dropped.
        out.append(("unknown_incompat_flag", reframe_v2(f, 0x02)))
        # Signed (signing not set up here): must be dropped, not obeyed.
        out.append(("signed", reframe_v2(f, 0x01, bytes(rng.randrange(256) for _ in range(13)))))
    # An id no dialect has (CRC_EXTRA unknown: cannot be checked, so cannot be trusted).
    unknown = bytearray(valid_v2[0])
    unknown[7:10] = bytes([0xEF, 0xCD, 0xAB])
    out.append(("unknown_msgid", bytes(unknown)))
    out.append(("empty", b""))
    out.append(("all_stx_v2", b"\xfd" * 65_000))
    out.append(("all_stx_v1", b"\xfe" * 4096))
    for _ in range(300):
        n = rng.choice([1, 2, 5, 11, 12, 20, 64, 280, 1500])
        body = bytes(rng.randrange(256) for _ in range(n))
        out.append(("noise", rng.choice([b"", b"\xfd", b"\xfe"]) + body))
    rng.shuffle(out)
    return out


class RawSender:
    """A plain UDP socket on 127.0.0.1 that throws datagrams at the autopilot's ports."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))

    def send(self, data: bytes, port: int):
        self.sock.sendto(data, ("127.0.0.1", port))

    def close(self):
        self.sock.close()
