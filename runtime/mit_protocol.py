"""The "MIT mode" CAN protocol of the MIT Mini Cheetah actuator controller and the CubeMars
(T-Motor) AK drives: packing and scaling only (standard library; no bus).

Public descriptions used: Ben Katz's Mini Cheetah motor-controller firmware, `CAN_com.cpp`
(os.mbed.com/users/benkatz/code/HKC_MiniCheetah, functions pack_cmd / unpack_reply /
float_to_uint / uint_to_float) and the CubeMars AK-series driver manual ("MIT mode" /
"servo and MIT mode" chapter), which documents the same frames.

Command, host -> drive, 8 bytes on the drive's CAN id (standard 11-bit frame):

    p  16 bits  [P_MIN, P_MAX] rad        data[0] = p >> 8,   data[1] = p & 0xFF
    v  12 bits  [V_MIN, V_MAX] rad/s      data[2] = v >> 4,   data[3] = (v & 0xF) << 4 | kp >> 8
    kp 12 bits  [0, KP_MAX] N*m/rad       data[4] = kp & 0xFF
    kd 12 bits  [0, KD_MAX] N*m*s/rad     data[5] = kd >> 4,  data[6] = (kd & 0xF) << 4 | t >> 8
    t  12 bits  [T_MIN, T_MAX] N*m        data[7] = t & 0xFF

The drive applies tau = kp (p - p_meas) + kd (v - v_meas) + t. Sending kp = kd = 0 makes it a
torque amplifier (what this project needs: the controller computes eq. 8 itself).

Reply, drive -> host, 6 bytes (Katz) or 8 (CubeMars adds temperature and an error code):

    data[0] = drive id, p 16 bits = data[1] << 8 | data[2],
    v 12 bits = data[3] << 4 | data[4] >> 4, i/t 12 bits = (data[4] & 0xF) << 8 | data[5],
    [data[6] = temperature, data[7] = error code, 0 = none]

Special frames (8 bytes): FF FF FF FF FF FF FF FC enter motor mode, ... FD exit motor mode
(the drive stops applying torque), ... FE set the current position as zero.

Scaling: x -> int((x - min) * (2^bits - 1) / (max - min)), clamped to [min, max] first (the
firmware truncates; so does this); int -> x = i * (max - min) / (2^bits - 1) + min. The
ranges are per drive model and firmware: take them from the drive's manual (`Limits`).
"""
from __future__ import annotations

from dataclasses import dataclass

ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
SET_ZERO = bytes([0xFF] * 7 + [0xFE])


class ProtocolError(ValueError):
    """A frame that is not a valid MIT-mode reply (length, id)."""


@dataclass(frozen=True)
class Limits:
    """The scaling ranges of one drive (SI: rad, rad/s, N*m/rad, N*m*s/rad, N*m)."""
    p_min: float = -12.5
    p_max: float = 12.5
    v_min: float = -65.0
    v_max: float = 65.0
    kp_max: float = 500.0
    kd_max: float = 5.0
    t_min: float = -18.0
    t_max: float = 18.0

    def __post_init__(self):
        for lo, hi, name in ((self.p_min, self.p_max, "p"), (self.v_min, self.v_max, "v"),
                             (0.0, self.kp_max, "kp"), (0.0, self.kd_max, "kd"),
                             (self.t_min, self.t_max, "t")):
            if not (lo < hi) or hi - lo == float("inf"):
                raise ValueError(f"MIT limits: {name} range [{lo}, {hi}] must be finite with min < max")

    @property
    def p_lsb(self) -> float:
        """Position resolution of a reply, rad."""
        return (self.p_max - self.p_min) / 65535.0

    @property
    def t_lsb(self) -> float:
        return (self.t_max - self.t_min) / 4095.0


#: The Mini Cheetah firmware's constants (Katz, CAN_com.cpp / user_config). CubeMars AK drives
#: use the same frame with per-model v and t ranges: set them from the drive's manual.
MINI_CHEETAH = Limits()


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """x clamped to [lo, hi] and scaled onto 0 .. 2^bits - 1 (truncating, as the firmware)."""
    if x != x:                                  # NaN has no frame value: refuse it
        raise ValueError("cannot pack NaN")
    x = lo if x < lo else hi if x > hi else x
    top = (1 << bits) - 1
    i = int((x - lo) * top / (hi - lo))
    return top if i > top else i


def uint_to_float(i: int, lo: float, hi: float, bits: int) -> float:
    return i * (hi - lo) / ((1 << bits) - 1) + lo


def pack_command(p: float, v: float, kp: float, kd: float, t: float, lim: Limits = MINI_CHEETAH) -> bytes:
    """The 8-byte command frame's data."""
    pi = float_to_uint(p, lim.p_min, lim.p_max, 16)
    vi = float_to_uint(v, lim.v_min, lim.v_max, 12)
    kpi = float_to_uint(kp, 0.0, lim.kp_max, 12)
    kdi = float_to_uint(kd, 0.0, lim.kd_max, 12)
    ti = float_to_uint(t, lim.t_min, lim.t_max, 12)
    return bytes((pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (kpi >> 8), kpi & 0xFF,
                  kdi >> 4, ((kdi & 0xF) << 4) | (ti >> 8), ti & 0xFF))


def unpack_command(data, lim: Limits = MINI_CHEETAH) -> tuple:
    """(p, v, kp, kd, t) of a command frame (the drive's side; for simulated drives)."""
    if len(data) != 8:
        raise ProtocolError(f"MIT command: 8 data bytes expected, got {len(data)}")
    d = data
    pi = (d[0] << 8) | d[1]
    vi = (d[2] << 4) | (d[3] >> 4)
    kpi = ((d[3] & 0xF) << 8) | d[4]
    kdi = (d[5] << 4) | (d[6] >> 4)
    ti = ((d[6] & 0xF) << 8) | d[7]
    return (uint_to_float(pi, lim.p_min, lim.p_max, 16), uint_to_float(vi, lim.v_min, lim.v_max, 12),
            uint_to_float(kpi, 0.0, lim.kp_max, 12), uint_to_float(kdi, 0.0, lim.kd_max, 12),
            uint_to_float(ti, lim.t_min, lim.t_max, 12))


def pack_reply(drive_id: int, p: float, v: float, t: float, lim: Limits = MINI_CHEETAH,
               temperature=None, error=None) -> bytes:
    """The reply frame's data: 6 bytes, or 8 with temperature (deg C + 40, CubeMars) and
    error code."""
    pi = float_to_uint(p, lim.p_min, lim.p_max, 16)
    vi = float_to_uint(v, lim.v_min, lim.v_max, 12)
    ti = float_to_uint(t, lim.t_min, lim.t_max, 12)
    out = bytes((drive_id & 0xFF, pi >> 8, pi & 0xFF, vi >> 4, ((vi & 0xF) << 4) | (ti >> 8), ti & 0xFF))
    if temperature is not None or error is not None:
        temp = 0 if temperature is None else max(0, min(255, int(temperature) + 40))
        out += bytes((temp, 0 if error is None else int(error) & 0xFF))
    return out


def unpack_reply_raw(data) -> tuple:
    """(drive id, p_int 0..65535, v_int, t_int, error code or 0) of a reply frame."""
    if len(data) not in (6, 8):
        raise ProtocolError(f"MIT reply: 6 or 8 data bytes expected, got {len(data)}")
    d = data
    err = d[7] if len(d) == 8 else 0
    return d[0], (d[1] << 8) | d[2], (d[3] << 4) | (d[4] >> 4), ((d[4] & 0xF) << 8) | d[5], err


def unpack_reply(data, lim: Limits = MINI_CHEETAH) -> tuple:
    """(drive id, p rad, v rad/s, t N*m, error code) of a reply frame."""
    i, pi, vi, ti, err = unpack_reply_raw(data)
    return (i, uint_to_float(pi, lim.p_min, lim.p_max, 16), uint_to_float(vi, lim.v_min, lim.v_max, 12),
            uint_to_float(ti, lim.t_min, lim.t_max, 12), err)
