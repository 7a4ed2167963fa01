"""A person is a disc to the collision rule (issue 22): a standing person's heading says nothing
about where its body is; at the kerb only a cover deeper than the kerb inset is a hit. The cover
study (studies/pedestrian_cover.py) applies the same rule to SUMO's own drivers."""

from __future__ import annotations

import numpy as np

from gp3_ros.rules.infractions import discs_touch_box, pedestrians_hit

CAR = dict(c=np.zeros(2), yaw=0.3, length=5.0, width=1.8)


def _beside(offsets) -> np.ndarray:
    """Points ``offsets`` m outside the car's left side (negative: inside), mid-length."""
    left = np.array([-np.sin(CAR["yaw"]), np.cos(CAR["yaw"])])
    return np.array([(0.9 + o) * left for o in offsets])


def test_a_person_is_a_disc_touched_within_its_radius():
    pts = _beside([0.3, 0.2, -0.1])
    assert discs_touch_box(CAR["c"], CAR["yaw"], CAR["length"], CAR["width"], pts,
                           np.full(3, 0.25)).tolist() == [False, True, True]
    # beyond a corner the distance is to the corner, not to the side lines' extensions
    corner = np.array([2.5, 0.9]) @ np.array([[np.cos(0.3), np.sin(0.3)],
                                              [-np.sin(0.3), np.cos(0.3)]])
    out = corner + 0.2 * np.array([np.cos(0.3 + np.pi / 4), np.sin(0.3 + np.pi / 4)])
    assert discs_touch_box(CAR["c"], CAR["yaw"], 5.0, 1.8, out[None], [0.25]).tolist() == [True]
    far = corner + 0.3 * np.array([np.cos(0.3 + np.pi / 4), np.sin(0.3 + np.pi / 4)])
    assert discs_touch_box(CAR["c"], CAR["yaw"], 5.0, 1.8, far[None], [0.25]).tolist() == [False]


def test_a_person_at_the_kerb_is_hit_only_deeper_than_the_kerb_inset():
    # centre 0.2 / 0.3 m inside the car's side: at the kerb (inset 0.5, radius 0.25) the first
    # is the overhang tolerated, the second a hit; on a crossing both are hits
    pts = _beside([-0.2, -0.3])
    r = np.full(2, 0.25)
    kerb = pedestrians_hit(CAR["c"], CAR["yaw"], 5.0, 1.8, pts, r, np.ones(2, bool), 0.5)
    exposed = pedestrians_hit(CAR["c"], CAR["yaw"], 5.0, 1.8, pts, r, np.zeros(2, bool), 0.5)
    assert kerb.tolist() == [False, True] and exposed.tolist() == [True, True]
