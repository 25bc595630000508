"""Offboard setpoints as real clients send them, and every way to spoil one.

The forms are the ones MAVSDK, MAVProxy and pymavlink scripts put on the wire
(mavlink_compat.md §10.2-10.3: SET_POSITION_TARGET_LOCAL_NED type_mask bit set = field
ignored; SET_ATTITUDE_TARGET; and the Air-Ball AIRBALL_POSE_SETPOINT). Each form is built around
a hover point, so its valid version holds the vehicle where it is; the spoiled versions put a
NaN, an infinity or an out-of-range value into one field the form *uses* (PX4 reads only those),
or use a frame, flag or quaternion the vehicle must refuse. The refusal reasons are the
autopilot's (autopilot/src/link/setpoint.rs `Refusal`), named by the STATUSTEXT each one sends.
"""
import math
from dataclasses import dataclass, field

NAN, INF = float("nan"), float("inf")
F32_MAX = 3.4028234663852886e38

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED (set = ignore).
POS, VEL, ACC, FORCE, YAW, YAW_RATE = 7, 56, 448, 512, 1024, 2048
LOCAL_NED, BODY_NED = 1, 8

#: (name, frame, type_mask): what each client sends.
POSITION_TARGET_FORMS = [
    ("pymavlink position", LOCAL_NED, VEL | ACC | YAW | YAW_RATE),              # 3576
    ("MAVSDK position+yaw", LOCAL_NED, VEL | ACC | YAW_RATE),                   # 2552
    ("MAVSDK velocity+yaw", LOCAL_NED, POS | ACC | YAW_RATE),                   # 2503
    ("MAVSDK position+velocity+yaw", LOCAL_NED, ACC | YAW_RATE),                # 2496
    ("MAVSDK position+velocity+acceleration+yaw", LOCAL_NED, YAW_RATE),         # 2048
    ("MAVSDK acceleration", LOCAL_NED, POS | VEL | YAW | YAW_RATE),             # 3135
    ("MAVSDK body velocity+yaw rate", BODY_NED, POS | ACC | YAW),               # 1479
    ("MAVProxy velocity", LOCAL_NED, POS | ACC | YAW | YAW_RATE),               # 3527
    # PX4's fixed-wing setpoint-type bits (12-15) mean nothing to a multicopter: ignored.
    ("position with PX4 loiter bits", LOCAL_NED, VEL | ACC | YAW | YAW_RATE | 12288),
]

#: Refusal texts (STATUSTEXT) by reason.
TEXT = {
    "nonfinite": "NaN/inf",
    "position": "position out of range",
    "velocity": "velocity out of range",
    "accel": "acceleration out of range",
    "rate": "rate out of range",
    "thrust": "thrust out of range",
    "quaternion": "quaternion not unit",
    "frame": "frame unsupported",
    "force": "force not supported",
    "empty": "no position, velocity or acceleration",
}

#: Out-of-range magnitudes per kind (the autopilot's limits: 1e4 m, 50 m/s, 100 m/s², 50 rad/s).
HUGE = {"position": 1e5, "velocity": 1e3, "accel": 1e4, "rate": 1e3}


@dataclass
class Setpoint:
    """One setpoint message, ready to send: `send(mav, target_system)`."""

    label: str
    kind: str                        # "position_target", "attitude", "pose"
    fields: dict = field(default_factory=dict)
    reason: str = ""                 # expected refusal reason ("" = valid)

    def send(self, mav, ts):
        f = self.fields
        if self.kind == "position_target":
            mav.set_position_target_local_ned_send(
                0, ts, 1, f["frame"], f["mask"], *f["p"], *f["v"], *f["a"], f["yaw"],
                f["yaw_rate"])
        elif self.kind == "attitude":
            mav.set_attitude_target_send(0, ts, 1, f["mask"], list(f["q"]), *f["rates"],
                                         f["thrust"], list(f["thrust_body"]))
        else:
            mav.airball_pose_setpoint_send(0, ts, 1, f["mask"], *f["p"], *f["v"], *f["a"],
                                           list(f["q"]), *f["w"])


def level_q(yaw):
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def roll_q(yaw, roll):
    """Heading `yaw` then roll `roll` (ZYX), as (w, x, y, z)."""
    cy, sy, cr, sr = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(roll / 2), math.sin(roll / 2)
    return (cy * cr, cy * sr, sy * sr, sy * cr)


def _used_fields(frame, mask):
    """(field name, index, kind) the form uses."""
    out = []
    if frame == LOCAL_NED and not mask & POS:
        out += [("p", i, "position") for i in range(3)]
    if not mask & VEL:
        out += [("v", i, "velocity") for i in range(3)]
    if not mask & ACC:
        out += [("a", i, "accel") for i in range(3)]
    if not mask & YAW:
        out.append(("yaw", None, "yaw"))
    if not mask & YAW_RATE:
        out.append(("yaw_rate", None, "rate"))
    return out


def position_target(frame, mask, hover, yaw, label=""):
    return Setpoint(label, "position_target", dict(
        frame=frame, mask=mask, p=list(hover), v=[0.0, 0.0, 0.0], a=[0.0, 0.0, 0.0],
        yaw=yaw, yaw_rate=0.0))


def valid_forms(hover, yaw):
    """Every form once, holding `hover` with heading `yaw`."""
    out = [position_target(fr, mask, hover, yaw, name) for name, fr, mask in POSITION_TARGET_FORMS]
    out.append(Setpoint("attitude only (level)", "attitude", dict(
        mask=7 | 64, q=level_q(yaw), rates=(0.0, 0.0, 0.0), thrust=0.0,
        thrust_body=(0.0, 0.0, 0.0))))
    out.append(pose(hover, yaw, "AIRBALL_POSE_SETPOINT hold"))
    return out


def pose(hover, yaw, label="", **over):
    f = dict(mask=0, p=list(hover), v=[0.0, 0.0, 0.0], a=[0.0, 0.0, 0.0], q=level_q(yaw),
             w=[0.0, 0.0, 0.0])
    f.update(over)
    return Setpoint(label, "pose", f)


def _spoil(sp, name, index, value, reason, label):
    f = {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in sp.fields.items()}
    if index is None:
        f[name] = value
    else:
        f[name][index] = value
    return Setpoint(label, sp.kind, f, reason)


def bad_setpoints(hover, yaw):
    """Every spoiled setpoint: NaN, ±inf and an out-of-range value in every used field of every
    form, then bad frames/flags, quaternions, thrusts and rates of the other messages."""
    out = []
    for name, frame, mask in POSITION_TARGET_FORMS:
        base = position_target(frame, mask, hover, yaw)
        for fname, idx, kind in _used_fields(frame, mask):
            where = f"{name}: {fname}{'' if idx is None else 'xyz'[idx]}"
            for v in (NAN, INF, -INF):
                out.append(_spoil(base, fname, idx, v, "nonfinite", f"{where} = {v}"))
            if kind in HUGE:
                for v in (HUGE[kind], -F32_MAX):
                    out.append(_spoil(base, fname, idx, v, kind, f"{where} = {v:g}"))
    pos_only = position_target(LOCAL_NED, VEL | ACC | YAW | YAW_RATE, hover, yaw)
    for frame in (0, 7, 9, 12, 21, 200):        # GLOBAL, LOCAL_OFFSET, BODY_OFFSET, BODY_FRD, …
        out.append(_spoil(pos_only, "frame", None, frame, "frame", f"frame {frame}"))
    # BODY_NED never carries a position (PX4): a position-only BODY_NED message is empty.
    out.append(_spoil(pos_only, "frame", None, BODY_NED, "empty", "BODY_NED position only"))
    out.append(_spoil(pos_only, "mask", None, 4095, "empty", "everything ignored"))
    acc = position_target(LOCAL_NED, POS | VEL | YAW | YAW_RATE | FORCE, hover, yaw)
    out.append(Setpoint("FORCE with acceleration", acc.kind, acc.fields, "force"))

    att = dict(mask=7 | 64, q=level_q(yaw), rates=(0.0, 0.0, 0.0), thrust=0.0,
               thrust_body=(0.0, 0.0, 0.0))
    base = Setpoint("", "attitude", att)
    # Quaternions that are rotations far from level: flown by mistake they would show at once.
    r90 = roll_q(yaw, math.pi / 2)
    for i in range(4):
        for v in (NAN, INF):
            out.append(_spoil(base, "q", i, v, "nonfinite", f"attitude q[{i}] = {v}"))
    for scale in (0.0, 0.5, 1.05, 2.0, 1e30):
        out.append(_spoil(base, "q", None, None, "quaternion", f"attitude |q| = {scale:g}"))
        out[-1].fields["q"] = tuple(scale * c for c in r90)
    thr = dict(att, mask=7)
    for v, reason in ((NAN, "nonfinite"), (INF, "nonfinite"), (1.5, "thrust"), (-2.0, "thrust")):
        out.append(Setpoint(f"attitude thrust = {v}", "attitude", dict(thr, thrust=v), reason))
    tb = dict(att, mask=7 | 32)
    for vec, reason in (((0, 0, NAN), "nonfinite"), ((2.0, 0, 0), "thrust"),
                        ((0, -INF, 0), "nonfinite")):
        out.append(Setpoint(f"attitude thrust_body = {vec}", "attitude",
                            dict(tb, thrust_body=vec), reason))
    rates = dict(att, mask=128 | 64)
    for i in range(3):
        for v, reason in ((NAN, "nonfinite"), (1e3, "rate")):
            r = [0.0, 0.0, 0.0]
            r[i] = v
            out.append(Setpoint(f"attitude rate[{i}] = {v:g}", "attitude",
                                dict(rates, rates=tuple(r)), reason))
    out.append(Setpoint("attitude: everything ignored", "attitude", dict(att, mask=7 | 64 | 128),
                        "empty"))

    pbase = pose(hover, yaw)
    for fname, kind in (("p", "position"), ("v", "velocity"), ("a", "accel"), ("w", "rate")):
        for i in range(3):
            for v in (NAN, INF):
                out.append(_spoil(pbase, fname, i, v, "nonfinite", f"pose {fname}[{i}] = {v}"))
            out.append(_spoil(pbase, fname, i, HUGE[kind], kind, f"pose {fname}[{i}] huge"))
    for i in range(4):
        out.append(_spoil(pbase, "q", i, NAN, "nonfinite", f"pose q[{i}] = nan"))
    for scale in (0.0, 1.05, 3.0):
        sp = _spoil(pbase, "q", None, None, "quaternion", f"pose |q| = {scale:g}")
        sp.fields["q"] = tuple(scale * c for c in r90)
        out.append(sp)
    out.append(_spoil(pbase, "mask", None, 31, "empty", "pose: everything ignored"))
    return out
