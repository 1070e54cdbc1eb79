"""What the ego car sees, Section 4.5.1: the closest car ahead in its current lane ("c") and in the other lane
("o"), and the transition theta in {1, ..., 7} between two consecutive scenes.

A car is "ahead" when its gap s = (its front - its length) - (the ego's front) satisfies s >= -(d + gamma) (d the
ego's length, gamma = 0), in either lane (in the current lane a gap s < 0 is a collision, which G excludes anyway).
Reading where no car is within s_max = 90 m: the lane's closest car is the nearest car ahead beyond detection, with
s = s_max and its own speed (the min{s_max, .} of (4.52)-(4.53) keeps such a car at s_max until it comes into
range; it is the same car when it does); a lane with no car ahead at all has the identity ``FREE_LANE - lane``
and the highest speed of V.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FREE_LANE", "Scene", "closest_ahead", "classify_transition", "TRANSITIONS"]

FREE_LANE = -1
TRANSITIONS = {
    1: "c remains, o remains", 2: "c remains, new o", 3: "new c, new o", 4: "new c, o remains",
    5: "o becomes c, new o", 6: "o becomes c, c becomes o", 7: "new c, c becomes o",
}


@dataclass(frozen=True)
class Scene:
    """The ego's lane, gaps s_c, s_o [m] (capped at s_max), its speed v_m [m/s], the speeds v_c, v_o [m/s] and the
    identities of the two closest cars ahead."""

    lane: int
    s_c: float
    s_o: float
    v_m: float
    v_c: float
    v_o: float
    id_c: int
    id_o: int


def closest_ahead(ego_front: float, ego_lane: int, ego_speed: float, front, lane, length, speed, ids, *,
                  ego_length: float = 6.0, gamma: float = 0.0, s_max: float = 90.0, free_speed: float = 27.2,
                  lanes: int = 2) -> Scene:
    """The scene of a two-lane road from the other cars' front positions, lanes, lengths, speeds and integer
    identities (arrays of one entry per car)."""
    front, lane, length, speed, ids = (np.asarray(a) for a in (front, lane, length, speed, ids))
    if lanes != 2:
        raise ValueError(f"the driving model of Section 4.5.1 has two lanes, got lanes={lanes}")
    gap = front - length - ego_front
    out = []
    for ln in (ego_lane, 1 - ego_lane):
        k = np.flatnonzero((lane == ln) & (gap >= -(ego_length + gamma)))
        if k.size == 0:
            out.append((s_max, free_speed, FREE_LANE - ln))
            continue
        j = k[np.argmin(gap[k])]
        out.append((min(float(gap[j]), s_max), float(speed[j]), int(ids[j])))
    (s_c, v_c, id_c), (s_o, v_o, id_o) = out
    return Scene(int(ego_lane), s_c, s_o, float(ego_speed), v_c, v_o, id_c, id_o)


def classify_transition(before: Scene, after: Scene) -> int:
    """theta of Section 4.5.1 from the identities of the closest cars ahead at t (``before``) and t + 1 (``after``,
    in the ego's lanes at t + 1: after a lane change its current lane is the other lane of t)."""
    c, o, c1, o1 = before.id_c, before.id_o, after.id_c, after.id_o
    if c1 == c:
        return 1 if o1 == o else 2
    if c1 == o:
        return 6 if o1 == c else 5
    if o1 == o:
        return 4
    return 7 if o1 == c else 3
