"""What a mission file says beside the target's path (``mission.py`` reads that): its
``obstacles`` and its ``formation``::

    obstacles:                      # keep-out volumes, ENU m (obstacles.py)
      - cylinder: {center_m: [x, y], radius_m: r, floor_m: 0, ceiling_m: 10}
      - sphere: {center_m: [x, y, z], radius_m: r}
      - box: {min_m: [x, y, z], max_m: [x, y, z]}
      - no_fly: {points_m: [[x, y], [x, y], [x, y], ...], floor_m: 0, ceiling_m: 5}
    avoidance: {influence_m: 1.5, gain_m3_s: 0.5}   # the field's gains (obstacles.AvoidParams)
    formation:                      # several vehicles about the target (formation.py)
      slots_m: [[0, -2], [0, 0], [0, 2]]  # offsets [x, y] or [x, y, z], m, one per vehicle
      frame: heading                # or enu: x along the target's course, y to its left
      min_separation_m: 1.0         # no two vehicles nearer (centre to centre)

Each also takes ``margin_m`` (default 0.5: no vehicle comes closer to the
surface) and ``name``. A cylinder's and a no-fly zone's floor and ceiling are
optional (unbounded). At most MAX_OBSTACLES, and a no-fly zone has at most
MAX_VERTICES vertices. A formation has 1 to MAX_SLOTS slots, at least min_separation_m apart.
"""

from __future__ import annotations

import math

from .formation import FRAMES, FormationParams
from .obstacles import NON_NEGATIVE_AVOID
from .shapes import Obstacle, Sphere, box, cylinder, no_fly

MAX_OBSTACLES = 200
MAX_SLOTS = 64
FORMATION_KEYS = {"slots_m", "frame", "min_separation_m"}
# the vehicle's stopping stays its own
AVOIDANCE_KEYS = {"influence_m", "gain_m3_s", "max_repulsion_m_s", "buffer_m", "accuracy_pad", "accuracy_pad_max_m"}
MAX_VERTICES = 200
COMMON = {"margin_m", "name"}
KINDS = {
    "cylinder": ({"center_m", "radius_m"}, {"floor_m", "ceiling_m"} | COMMON),
    "sphere": ({"center_m", "radius_m"}, COMMON),
    "box": ({"min_m", "max_m"}, COMMON),
    "no_fly": ({"points_m"}, {"floor_m", "ceiling_m"} | COMMON),
}


def parse_obstacles(ck, doc) -> tuple[Obstacle, ...]:
    """The obstacles of a mission document's ``obstacles`` value (``ck``: mission.py's checker, which
    names the file and the key of anything wrong)."""
    if doc is None:
        return ()
    if not isinstance(doc, list):
        raise ck.fail("obstacles", "must be a list of obstacles, each a one-key mapping (cylinder, sphere, box, "
                                   "no_fly)")
    if len(doc) > MAX_OBSTACLES:
        raise ck.fail("obstacles", f"at most {MAX_OBSTACLES} obstacles, got {len(doc)}")
    return tuple(_one(ck, item, f"obstacles[{i}]") for i, item in enumerate(doc))


def _one(ck, item, key: str) -> Obstacle:
    if not isinstance(item, dict) or len(item) != 1:
        raise ck.fail(key, f"must be a one-key mapping, one of {', '.join(KINDS)}")
    kind, body = next(iter(item.items()))
    if kind not in KINDS:
        raise ck.fail(f"{key}.{kind}", f"unknown obstacle (known: {', '.join(KINDS)})")
    key = f"{key}.{kind}"
    required, optional = KINDS[kind]
    ck.mapping(body, key, required, optional)
    margin = ck.number(body.get("margin_m", 0.5), f"{key}.margin_m", non_negative=True)
    name = ck.text(body.get("name", kind), f"{key}.name")
    floor = ck.number(body.get("floor_m", -math.inf), f"{key}.floor_m") if "floor_m" in body else -math.inf
    ceiling = ck.number(body["ceiling_m"], f"{key}.ceiling_m") if "ceiling_m" in body else math.inf
    if floor >= ceiling:
        raise ck.fail(f"{key}.ceiling_m", f"must be above the floor ({floor:g} m), got {ceiling:g}")
    try:
        if kind == "cylinder":
            c = ck.point(body["center_m"], f"{key}.center_m", 0.0)
            return cylinder(c[:2], ck.number(body["radius_m"], f"{key}.radius_m", positive=True), floor, ceiling,
                            margin, name)
        if kind == "sphere":
            return Sphere(ck.point(body["center_m"], f"{key}.center_m", None),
                          ck.number(body["radius_m"], f"{key}.radius_m", positive=True), margin, name)
        if kind == "box":
            return box(ck.point(body["min_m"], f"{key}.min_m", None), ck.point(body["max_m"], f"{key}.max_m", None),
                       margin, name)
        points = body["points_m"]
        if not isinstance(points, list) or not 3 <= len(points) <= MAX_VERTICES:
            raise ck.fail(f"{key}.points_m", f"must be a list of 3 to {MAX_VERTICES} points [x, y]")
        vertices = tuple(ck.point(p, f"{key}.points_m[{j}]", 0.0)[:2] for j, p in enumerate(points))
        return no_fly(vertices, floor, ceiling, margin, name)
    except ValueError as exc:  # the shape's own checks (a flat polygon, a box inside out)
        raise ck.fail(key, str(exc)) from None


def parse_formation(ck, doc) -> tuple[list, FormationParams] | None:
    """The slots and parameters of a mission document's ``formation`` value, or None."""
    if doc is None:
        return None
    ck.mapping(doc, "formation", {"slots_m"}, FORMATION_KEYS - {"slots_m"})
    slots = doc["slots_m"]
    if not isinstance(slots, list) or not 1 <= len(slots) <= MAX_SLOTS:
        raise ck.fail("formation.slots_m", f"must be a list of 1 to {MAX_SLOTS} offsets [x, y] or [x, y, z]")
    offsets = [ck.point(s, f"formation.slots_m[{i}]", 0.0) for i, s in enumerate(slots)]
    frame = doc.get("frame", "heading")
    if frame not in FRAMES:
        raise ck.fail("formation.frame", f"must be one of {', '.join(FRAMES)}, got {frame!r}")
    separation = ck.number(doc.get("min_separation_m", 1.0), "formation.min_separation_m", positive=True)
    for i in range(len(offsets)):
        for j in range(i + 1, len(offsets)):
            if math.dist(offsets[i], offsets[j]) < separation:
                raise ck.fail(f"formation.slots_m[{j}]", f"is {math.dist(offsets[i], offsets[j]):.2f} m from "
                                                         f"slot {i}, nearer than min_separation_m ({separation:g} m)")
    return offsets, FormationParams(min_separation_m=separation, frame=frame)


def parse_avoidance(ck, doc) -> dict[str, float]:
    """The mission's ``avoidance`` overrides of the field's gains (each a number > 0; buffer_m and the
    accuracy pad's >= 0)."""
    if doc is None:
        return {}
    ck.mapping(doc, "avoidance", set(), AVOIDANCE_KEYS)
    return {k: ck.number(v, f"avoidance.{k}", positive=k not in NON_NEGATIVE_AVOID,
                         non_negative=k in NON_NEGATIVE_AVOID)
            for k, v in doc.items()}
