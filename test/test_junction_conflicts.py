"""Junction conflict geometry on degenerate SUMO shapes."""

from types import SimpleNamespace

import numpy as np
from shapely.geometry import LineString

from gp3_ros.rules.junction_conflicts import JunctionConflicts


def _with_lanes(**shapes):
    jc = JunctionConflicts.__new__(JunctionConflicts)  # only the geometry helper is exercised
    jc.index = SimpleNamespace(lanes={k: SimpleNamespace(shape=np.asarray(v, float))
                                      for k, v in shapes.items()})
    return jc


def test_a_zero_length_internal_lane_still_makes_a_line():
    # SUMO's Braunschweig net has internal lanes whose shape is one point repeated: shapely
    # refused the LineString (GEOSException) and the route crashed.
    jc = _with_lanes(z=[[5.0, 7.0], [5.0, 7.0]])
    pts = jc._polyline(["z"])
    line = LineString(pts)
    assert len(pts) == 2 and 0.0 < line.length < 0.05
    assert np.allclose(pts[0], [5.0, 7.0])


def test_chained_lanes_drop_only_repeated_points():
    jc = _with_lanes(a=[[0, 0], [10, 0]], b=[[10, 0], [10, 5]])
    assert np.allclose(jc._polyline(["a", "b"]), [[0, 0], [10, 0], [10, 5]])
