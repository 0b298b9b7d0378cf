"""Frames and every conversion between them. Nothing else in the project
converts between ENU and NED, FLU and FRD, or the paper's command signs and
MAVLink's.

The one world frame
-------------------
``ENU``: local east-north-up metres, origin at the vehicle's home. This is the
paper's frame (its eq. 2 has gravity along -z) and the frame of missions,
target feeds, logs and the tracking law. Yaw in ENU (``yaw_enu_rad``) is
counter-clockwise from east, as in the paper's eq. 15.

The body frame of the law is ``FLU`` (x forward, y left, z up): eq. 15 rotates
V_C into it. The paper's normalised AR Drone commands follow FLU signs:

* pitch command > 0 flies forward, roll command > 0 flies *left*,
* yaw-rate command > 0 turns counter-clockwise seen from above,
* vertical command > 0 climbs.

MAVLink's neighbours differ from all of this: its local frame is ``NED``
(x north, y east, z down), its body frame ``FRD``, its yaw clockwise from
north, a positive roll (right side down) flies right, a positive pitch (nose
up) flies backwards, a positive body yaw rate turns clockwise.
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]

TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle into [-pi, pi)."""
    return (angle_rad + math.pi) % TWO_PI - math.pi


# --- world frame: ENU <-> NED ----------------------------------------------

def enu_to_ned(v_enu: Vec3) -> Vec3:
    """A position or velocity in ENU as NED: (e, n, u) -> (n, e, -u)."""
    e, n, u = v_enu
    return (n, e, -u)


def ned_to_enu(v_ned: Vec3) -> Vec3:
    """A position or velocity in NED as ENU: (n, e, d) -> (e, n, -d)."""
    n, e, d = v_ned
    return (e, n, -d)


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """Yaw counter-clockwise from east -> clockwise from north, in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_enu_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """Yaw clockwise from north -> counter-clockwise from east, in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def yaw_rate_enu_to_ned(yaw_rate_enu_rad_s: float) -> float:
    """Counter-clockwise (about up) -> clockwise (about down) yaw rate."""
    return -yaw_rate_enu_rad_s


def yaw_rate_ned_to_enu(yaw_rate_ned_rad_s: float) -> float:
    """Clockwise (about down) -> counter-clockwise (about up) yaw rate."""
    return -yaw_rate_ned_rad_s


# --- body frames: FLU (the law's) <-> FRD (MAVLink's) -----------------------

def flu_to_frd(v_flu: Vec3) -> Vec3:
    """A body vector in FLU as FRD: (f, l, u) -> (f, -l, -u)."""
    f, l, u = v_flu
    return (f, -l, -u)


def frd_to_flu(v_frd: Vec3) -> Vec3:
    """A body vector in FRD as FLU: (f, r, d) -> (f, -r, -d)."""
    f, r, d = v_frd
    return (f, -r, -d)


def world_enu_to_body_flu(v_enu: Vec3, yaw_enu_rad: float) -> Vec3:
    """Rotate a world ENU vector into the yaw-only body frame FLU (eq. 15)."""
    c, s = math.cos(yaw_enu_rad), math.sin(yaw_enu_rad)
    x, y, z = v_enu
    return (c * x + s * y, -s * x + c * y, z)


def body_flu_to_world_enu(v_flu: Vec3, yaw_enu_rad: float) -> Vec3:
    """Rotate a yaw-only body FLU vector into world ENU (inverse of eq. 15)."""
    c, s = math.cos(yaw_enu_rad), math.sin(yaw_enu_rad)
    f, l, u = v_flu
    return (c * f - s * l, s * f + c * l, u)


# --- attitude: the paper's tilt angles <-> MAVLink's roll and pitch ----------

def tilt_flu_to_mavlink(roll_left_rad: float, pitch_forward_rad: float) -> tuple[float, float]:
    """The law's tilt (roll that flies left, pitch that flies forward, both
    positive) as MAVLink (roll_rad right-side-down, pitch_rad nose-up)."""
    return (-roll_left_rad, -pitch_forward_rad)


def tilt_mavlink_to_flu(roll_rad: float, pitch_rad: float) -> tuple[float, float]:
    """MAVLink roll and pitch as the law's tilt (roll_left, pitch_forward)."""
    return (-roll_rad, -pitch_rad)


def euler_to_quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """Z-Y-X Euler angles (MAVLink: body FRD in NED) to a unit quaternion
    (w, x, y, z), scalar first as MAVLink sends it."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quaternion_to_euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """A unit quaternion (w, x, y, z) to Z-Y-X Euler (roll, pitch, yaw) in rad."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    sinp = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    pitch = math.asin(sinp)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quaternion_multiply(a: tuple[float, float, float, float],
                        b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """The rotation ``b`` then ``a`` (Hamilton product a * b, both (w, x, y, z))."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


# NED -> ENU is the rotation that takes north to east's place: 180 deg about the axis (1, 1, 0)/sqrt 2; FLU ->
# FRD is 180 deg about forward (x). As quaternions (w, x, y, z): those rotations' own
_ENU_FROM_NED = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)
_FRD_FROM_FLU = (0.0, 1.0, 0.0, 0.0)


def attitude_ned_frd_to_enu_flu(roll_rad: float, pitch_rad: float,
                                yaw_rad: float) -> tuple[float, float, float, float]:
    """MAVLink's attitude (Z-Y-X Euler of body FRD in NED) as the unit quaternion (w, x, y, z) of body FLU in
    ENU: what a viewer in the world frame draws."""
    q_ned_frd = euler_to_quaternion(roll_rad, pitch_rad, yaw_rad)
    return quaternion_multiply(quaternion_multiply(_ENU_FROM_NED, q_ned_frd), _FRD_FROM_FLU)


# --- geodetic <-> local NED (flat earth about home, good to a few km) ---------

EARTH_RADIUS_M = 6378137.0


def ned_to_geodetic(ned_m: Vec3, home_lat_deg: float, home_lon_deg: float, home_alt_m: float) -> Vec3:
    """A local NED offset from home as (lat_deg, lon_deg, alt_m above MSL)."""
    n, e, d = ned_m
    lat = home_lat_deg + math.degrees(n / EARTH_RADIUS_M)
    lon = home_lon_deg + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(home_lat_deg))))
    return (lat, lon, home_alt_m - d)


def geodetic_to_ned(lat_deg: float, lon_deg: float, alt_m: float,
                    home_lat_deg: float, home_lon_deg: float, home_alt_m: float) -> Vec3:
    """(lat_deg, lon_deg, alt_m above MSL) as a local NED offset from home."""
    n = math.radians(lat_deg - home_lat_deg) * EARTH_RADIUS_M
    e = math.radians(lon_deg - home_lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(home_lat_deg))
    return (n, e, home_alt_m - alt_m)


def local_origin(home_lat_deg: float, home_lon_deg: float, home_alt_m: float, home_local_ned_m: Vec3) -> Vec3:
    """A vehicle's local frame's origin (lat_deg, lon_deg, alt_m MSL), from its home and home's local position."""
    n, e, d = home_local_ned_m
    return ned_to_geodetic((-n, -e, -d), home_lat_deg, home_lon_deg, home_alt_m)


def origin_offset_enu_m(origin: Vec3, reference: Vec3) -> Vec3:
    """Where one local frame's origin (lat_deg, lon_deg, alt_m) is in another's, as an ENU offset (m): a
    point's position in the reference frame is its position in the other plus this."""
    return ned_to_enu(geodetic_to_ned(*origin, *reference))


# --- a positioning system's own axes (motion capture, UWB) -> ENU ----------------------------
#
# ``--pose-frame`` names them. Each row gives one ENU axis in the system's coordinates: east = row 0 . p,
# north = row 1 . p, up = row 2 . p. A rigid body's own x axis is the vehicle's forward (define it so in the
# mocap software, with the vehicle level and facing the system's +x).
#
# * ``enu``: x east, y north, z up (the mission's frame; a UWB system set up so).
# * ``ned``: x north, y east, z down.
# * ``yup``: OptiTrack Motive's default: y up, x and z horizontal, right-handed. x is east here and z is
#   therefore south (x cross y = z).
POSE_FRAMES: dict[str, tuple[Vec3, Vec3, Vec3]] = {
    "enu": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "ned": ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
    "yup": ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
}
# each frame's vertical axis in its own coordinates, and whether it points up (a yaw turns about it)
_POSE_VERTICAL: dict[str, tuple[int, float]] = {"enu": (2, 1.0), "ned": (2, -1.0), "yup": (1, 1.0)}


def pose_to_enu(v: Vec3, frame: str) -> Vec3:
    """A position or velocity in a positioning system's axes (``POSE_FRAMES``) as ENU."""
    rows = POSE_FRAMES[frame]
    return tuple(r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in rows)  # type: ignore[return-value]


def _rotate(q: tuple[float, float, float, float], v: Vec3) -> Vec3:
    """v rotated by the unit quaternion q (w, x, y, z)."""
    w, x, y, z = q
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz, v[2] + w * tz + x * ty - y * tx)


def pose_quaternion_to_yaw_enu(q: tuple[float, float, float, float], frame: str) -> float:
    """A rigid body's attitude (unit quaternion w, x, y, z: body to the system's axes) as the vehicle's yaw
    in ENU (counter-clockwise from east): where its forward axis (the body's x) points, seen from above."""
    n = math.sqrt(sum(c * c for c in q))
    if not (math.isfinite(n) and n > 1e-6):
        raise ValueError("not a rotation: a zero or non-finite quaternion")
    fe, fn, _ = pose_to_enu(_rotate((q[0] / n, q[1] / n, q[2] / n, q[3] / n), (1.0, 0.0, 0.0)), frame)
    if math.hypot(fe, fn) < 1e-6:
        raise ValueError("no heading: the body's forward axis points straight up or down")
    return math.atan2(fn, fe)


def pose_yaw_to_enu(yaw_rad: float, frame: str) -> float:
    """A yaw in a positioning system's axes (a right-handed turn about its vertical axis, from its x axis,
    as the system reports it) as the vehicle's yaw in ENU."""
    axis, _ = _POSE_VERTICAL[frame]
    half = yaw_rad / 2.0
    q = [math.cos(half), 0.0, 0.0, 0.0]
    q[1 + axis] = math.sin(half)
    return pose_quaternion_to_yaw_enu((q[0], q[1], q[2], q[3]), frame)
