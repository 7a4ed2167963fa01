"""A person is a disc to the collision rule (issue 22): a standing person's heading says nothing
about where its body is; at the kerb only a cover deeper than the kerb inset is a hit. The cover
study (studies/pedestrian_cover.py) applies the same rule to SUMO's own drivers."""

from __future__ import annotations

import numpy as np

from gp3_ros.rules.infractions import discs_touch_box, onto_walking_area, pedestrians_hit
from gp3_ros.world.sumo_session import sumo_angle_to_yaw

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


def test_a_person_sumo_has_on_a_walking_area_is_judged_on_it():
    square = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    assert onto_walking_area([1.0, 2.0], square).tolist() == [1.0, 2.0]  # inside: as it is
    assert np.allclose(onto_walking_area([5.0, 1.0], square), [4.0, 1.0])  # onto the edge
    assert np.allclose(onto_walking_area([-1.0, -1.0], square), [0.0, 0.0])  # the corner
    # farther off than SUMO's lateral offset reaches (half the area's width): not the area's
    assert onto_walking_area([7.0, 1.0], square, max_shift=2.0).tolist() == [7.0, 1.0]
    # a self-intersecting outline (SUMO writes some): inside by the even-odd rule
    bow = np.array([[0.0, 0.0], [4.0, 4.0], [4.0, 0.0], [0.0, 4.0]])
    assert onto_walking_area([3.5, 2.0], bow).tolist() == [3.5, 2.0]
    q = onto_walking_area([2.0, 3.5], bow)  # above both triangles: onto a diagonal
    assert np.isclose(np.hypot(*(q - [2.0, 3.5])), 0.75 * np.sqrt(2)) and np.isclose(q[1], 2.75)


def test_sumos_driver_passing_a_person_waiting_at_a_corner_is_no_collision():
    """town03 (rebuilt), junction 348, regular demand seed 0, t = 362.4 s, replayed with
    libsumo: ``ped_176`` waits on walking area ``:348_w0_0`` for crossing ``:348_c0``, and SUMO
    reports it 0.67 m beyond the kerb, in the right-turn lane ``:348_0_0``, where ``veh_179``
    (front at 273.43, 280.23, SUMO angle 258.1) passes: by SUMO's position its box covers the
    person 0.77 m deep; on the walking area, where SUMO has it, it is the kerb overhang."""
    outline = np.array([[255.24, 293.81], [256.65, 295.23], [277.21, 284.57], [278.63, 283.15],
                        [276.21, 281.68], [273.20, 281.51], [269.60, 282.64], [265.40, 285.06],
                        [260.62, 288.79]])
    person = np.array([276.47, 281.01])
    on_area = onto_walking_area(person, outline)
    assert 0.6 < float(np.hypot(*(on_area - person))) < 0.75
    yaw = float(sumo_angle_to_yaw(258.1))
    centre = np.array([273.43, 280.23]) - 2.5 * np.array([np.cos(yaw), np.sin(yaw)])
    r, kerb = np.array([0.25]), np.array([True])
    assert pedestrians_hit(centre, yaw, 5.0, 1.8, person[None], r, kerb, 0.5).tolist() == [True]
    assert pedestrians_hit(centre, yaw, 5.0, 1.8, on_area[None], r, kerb, 0.5).tolist() == [False]
