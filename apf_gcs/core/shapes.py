"""Keep-out shapes, in the local ENU frame, metres: :class:`Sphere`, and extrusions
(:class:`Extrusion`) of a 2-D footprint (a :class:`Circle`: a vertical cylinder, or a
:class:`Polygon`: a box or a no-fly zone) between a floor and a ceiling, each with a
margin. Each gives its signed distance and outward normal (:meth:`clearance`), exactly;
``obstacles.py`` puts the field and the filter about them. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol

from .frames import Vec3

Vec2 = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Circle:
    center_e_m: float
    center_n_m: float
    radius_m: float

    def signed_distance(self, e_m: float, n_m: float) -> tuple[float, Vec2]:
        de, dn = e_m - self.center_e_m, n_m - self.center_n_m
        r = math.hypot(de, dn)
        return r - self.radius_m, ((de / r, dn / r) if r > 1e-12 else (1.0, 0.0))


@dataclass(frozen=True, slots=True)
class Polygon:
    """A simple polygon, its vertices (east, north) in order (either way round)."""

    vertices_m: tuple[Vec2, ...]

    def __post_init__(self) -> None:
        if len(self.vertices_m) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(self.vertices_m)}")
        if abs(_signed_area(self.vertices_m)) < 1e-9:
            raise ValueError("a polygon's vertices must enclose an area (they are all on one line)")

    def signed_distance(self, e_m: float, n_m: float) -> tuple[float, Vec2]:
        vs = self.vertices_m
        best, nearest, inside = math.inf, vs[0], False
        for (ae, an), (be, bn) in zip(vs, vs[1:] + vs[:1], strict=True):
            if (an > n_m) != (bn > n_m) and e_m < ae + (n_m - an) * (be - ae) / (bn - an):
                inside = not inside  # a ray to the east crosses this edge
            ee, en = be - ae, bn - an
            k = ((e_m - ae) * ee + (n_m - an) * en) / (ee * ee + en * en)
            k = min(1.0, max(0.0, k))
            qe, qn = ae + k * ee, an + k * en
            d = math.hypot(e_m - qe, n_m - qn)
            if d < best:
                best, nearest = d, (qe, qn)
        if best > 1e-12:
            sign = -1.0 if inside else 1.0
            return sign * best, (sign * (e_m - nearest[0]) / best, sign * (n_m - nearest[1]) / best)
        return 0.0, _edge_normal(vs, nearest)


def _signed_area(vs: tuple[Vec2, ...]) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(vs, vs[1:] + vs[:1], strict=True))


def _edge_normal(vs: tuple[Vec2, ...], on: Vec2) -> Vec2:
    """The outward normal of the edge that ``on`` lies on (a point exactly on the outline)."""
    ccw = _signed_area(vs) > 0
    for a, b in zip(vs, vs[1:] + vs[:1], strict=True):
        ee, en = b[0] - a[0], b[1] - a[1]
        length = math.hypot(ee, en)
        if length > 0 and abs((on[0] - a[0]) * en - (on[1] - a[1]) * ee) / length < 1e-9:
            return (en / length, -ee / length) if ccw else (-en / length, ee / length)
    return (1.0, 0.0)


class Obstacle(Protocol):
    @property
    def name(self) -> str: ...

    @property
    def margin_m(self) -> float: ...

    def clearance(self, p: Vec3) -> tuple[float, Vec3]:
        """(the distance from p to the surface, m: <= 0 inside; the outward unit normal)."""
        ...


def _check(name: str, margin_m: float, **lengths: float) -> None:
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"obstacle {name}: the margin must be a finite number >= 0 m, got {margin_m!r}")
    for key, value in lengths.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"obstacle {name}: {key} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class Sphere:
    """``share``: the part of the filter's bound this vehicle may use: 1 for a still obstacle, 0.5 for
    another vehicle, which keeps away too (``formation.py``); ``reach_m``: its repulsion's reach, if not
    the field's (another vehicle's is short: its slot is near); ``velocity_enu_m_s``: another vehicle's,
    whose closing speed, not our own speed, is what the filter bounds; ``pad_m``: another vehicle's margin
    grows by this for the field and the filter (the two estimates' uncertainty), not for the clearance
    reported, which stays to the margin itself (the minimum separation)."""

    center_m: Vec3
    radius_m: float
    margin_m: float = 0.5
    name: str = "sphere"
    share: float = 1.0
    reach_m: float | None = None  # the repulsion's own reach (None: the field's influence_m)
    velocity_enu_m_s: Vec3 = (0.0, 0.0, 0.0)  # a moving obstacle's: the filter bounds the speed relative to it
    pad_m: float = 0.0

    def __post_init__(self) -> None:
        _check(self.name, self.margin_m, radius_m=self.radius_m)
        if not (math.isfinite(self.pad_m) and self.pad_m >= 0):
            raise ValueError(f"obstacle {self.name}: pad_m must be a finite number >= 0, got {self.pad_m!r}")
        if not 0 < self.share <= 1:
            raise ValueError(f"obstacle {self.name}: share must be in (0, 1], got {self.share!r}")

    def clearance(self, p: Vec3) -> tuple[float, Vec3]:
        d = (p[0] - self.center_m[0], p[1] - self.center_m[1], p[2] - self.center_m[2])
        r = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        return r - self.radius_m, ((d[0] / r, d[1] / r, d[2] / r) if r > 1e-12 else (1.0, 0.0, 0.0))


@dataclass(frozen=True, slots=True)
class Extrusion:
    """A footprint between a floor and a ceiling (ENU up, m; the defaults: from the ground to
    the sky, i.e. unbounded): a vertical cylinder, a box, a no-fly zone."""

    footprint: Circle | Polygon
    floor_m: float = -math.inf
    ceiling_m: float = math.inf
    margin_m: float = 0.5
    name: str = "obstacle"

    def __post_init__(self) -> None:
        _check(self.name, self.margin_m)
        if not (self.floor_m < self.ceiling_m) or math.isnan(self.floor_m) or math.isnan(self.ceiling_m):
            raise ValueError(f"obstacle {self.name}: the floor must be below the ceiling, got {self.floor_m!r} "
                             f"and {self.ceiling_m!r}")
        if isinstance(self.footprint, Circle):
            _check(self.name, self.margin_m, radius_m=self.footprint.radius_m)

    def clearance(self, p: Vec3) -> tuple[float, Vec3]:
        s, (ne, nn) = self.footprint.signed_distance(p[0], p[1])
        below, above = self.floor_m - p[2], p[2] - self.ceiling_m
        sz, nz = (below, -1.0) if below > above else (above, 1.0)  # the vertical signed distance
        if s > 0 and sz > 0:  # beside and above (or below): the distance to the rim
            d = math.hypot(s, sz)
            return d, (ne * s / d, nn * s / d, nz * sz / d)
        if s >= sz:
            return s, (ne, nn, 0.0)
        return sz, (0.0, 0.0, nz)


def cylinder(center_en_m: Vec2, radius_m: float, floor_m: float = -math.inf, ceiling_m: float = math.inf,
             margin_m: float = 0.5, name: str = "cylinder") -> Extrusion:
    return Extrusion(Circle(center_en_m[0], center_en_m[1], radius_m), floor_m, ceiling_m, margin_m, name)


def box(min_m: Vec3, max_m: Vec3, margin_m: float = 0.5, name: str = "box") -> Extrusion:
    """An axis-aligned box (ENU)."""
    (e0, n0, u0), (e1, n1, u1) = min_m, max_m
    if not (e0 < e1 and n0 < n1 and u0 < u1):
        raise ValueError(f"obstacle {name}: min_m must be below max_m on every axis, got {min_m} and {max_m}")
    return Extrusion(Polygon(((e0, n0), (e1, n0), (e1, n1), (e0, n1))), u0, u1, margin_m, name)


def no_fly(points_m: tuple[Vec2, ...], floor_m: float = -math.inf, ceiling_m: float = math.inf,
           margin_m: float = 0.5, name: str = "no-fly zone") -> Extrusion:
    return Extrusion(Polygon(tuple(points_m)), floor_m, ceiling_m, margin_m, name)


def translated(ob: Obstacle, offset_enu_m: Vec3) -> Obstacle:
    """The same obstacle moved by an offset (the flight lifts the mission's frame by ``--alt-offset``)."""
    de, dn, du = offset_enu_m
    if isinstance(ob, Sphere):
        c = ob.center_m
        return replace(ob, center_m=(c[0] + de, c[1] + dn, c[2] + du))
    if isinstance(ob, Extrusion):
        fp = ob.footprint
        moved = (replace(fp, center_e_m=fp.center_e_m + de, center_n_m=fp.center_n_m + dn)
                 if isinstance(fp, Circle) else Polygon(tuple((e + de, n + dn) for e, n in fp.vertices_m)))
        return replace(ob, footprint=moved, floor_m=ob.floor_m + du, ceiling_m=ob.ceiling_m + du)
    raise TypeError(f"cannot move a {type(ob).__name__}")
