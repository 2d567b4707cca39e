"""Ground-truth helpers: the static stability margin and the body's roll/pitch/yaw."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mrowa.firmware.kinematics import rot_x, rot_y, rot_z
from mrowa.plant.world import body_rpy_rad, support_margin_mm

coord = st.floats(-300, 300, allow_nan=False)
point = st.tuples(coord, coord)


def _inside(p, poly):
    """Ray-crossing point-in-polygon, independent of the hull code."""
    x, y = p
    n, c = len(poly), False
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            c = not c
    return c


def test_square_and_triangle():
    sq = [(0, 0), (100, 0), (100, 100), (0, 100)]
    assert support_margin_mm((50, 50), sq) == pytest.approx(50.0)
    assert support_margin_mm((10, 50), sq) == pytest.approx(10.0)
    assert support_margin_mm((150, 50), sq) == pytest.approx(-50.0)
    assert support_margin_mm((150, 150), sq) == pytest.approx(-50.0 * math.sqrt(2))
    assert support_margin_mm((100, 50), sq) == pytest.approx(0.0)
    tri = [(0, 0), (120, 0), (60, 90)]
    # the centroid of this isosceles triangle lies 30 mm above the base, and nearer the sides?
    d_side = abs(90 * 60 - 60 * 30) / math.hypot(90, 60)    # to the line through (0,0)-(60,90)
    assert support_margin_mm((60, 30), tri) == pytest.approx(min(30.0, d_side))
    # order and repeated feet do not matter; an interior foot does not either
    assert support_margin_mm((60, 30), tri[::-1] + [tri[0], (60, 20)]) == pytest.approx(min(30.0, d_side))


def test_degenerate_support():
    assert support_margin_mm((0, 0), []) == -math.inf
    assert support_margin_mm((3, 4), [(0, 0)]) == pytest.approx(-5.0)
    assert support_margin_mm((50, 10), [(0, 0), (100, 0)]) == pytest.approx(-10.0)
    assert support_margin_mm((50, 0), [(0, 0), (100, 0), (40, 0)]) == 0.0   # collinear: a segment
    assert support_margin_mm((150, 0), [(0, 0), (100, 0)]) == pytest.approx(-50.0)


@settings(max_examples=300, deadline=None)
@given(st.lists(point, min_size=3, max_size=6), point)
def test_margin_sign_is_inside_and_its_size_is_the_distance_to_the_edge(feet, com):
    arr = np.array(feet, dtype=float)
    # need a polygon with a real inside
    u, v = arr[1] - arr[0], arr[2:] - arr[0]
    assume(np.abs(u[0] * v[:, 1] - u[1] * v[:, 0]).max() > 20.0)
    m = support_margin_mm(com, feet)
    from mrowa.plant.world import _convex_hull
    hull = _convex_hull(arr)
    assume(len(hull) >= 3)
    # the margin's sign says whether the COM is inside, its size is the nearest edge
    if abs(m) > 1e-6:
        assert (m > 0) == _inside(com, hull)
    dists = []
    for i in range(len(hull)):
        a, b = np.array(hull[i]), np.array(hull[(i + 1) % len(hull)])
        L2 = (b - a) @ (b - a)          # can underflow to 0 for two nearly equal corners
        t = 0.0 if L2 == 0.0 else np.clip((np.array(com) - a) @ (b - a) / L2, 0, 1)
        dists.append(np.hypot(*(np.array(com) - a - t * (b - a))))
    assert abs(m) == pytest.approx(min(dists), abs=1e-6)
    # moving everything together changes nothing
    shift = np.array([37.0, -11.0])
    assert support_margin_mm(np.array(com) + shift, arr + shift) == pytest.approx(m, abs=1e-6)
    # a margin never exceeds the distance to any corner of the support polygon
    assert m <= np.min(np.hypot(*(np.array(hull) - np.array(com)).T)) + 1e-9


angle = st.floats(-1.4, 1.4)


@settings(max_examples=200, deadline=None)
@given(angle, angle, st.floats(-3.1, 3.1))
def test_rpy_round_trip_in_the_seeds_convention(roll, pitch, yaw):
    r = (rot_z(yaw) @ rot_x(pitch) @ rot_y(roll))[:3, :3]
    np.testing.assert_allclose(body_rpy_rad(r), [roll, pitch, yaw], atol=1e-9)


def test_pitch_up_is_the_nose_up():
    r = rot_x(0.1)[:3, :3]
    assert (r @ [0, 1, 0])[2] > 0
    assert body_rpy_rad(r)[1] == pytest.approx(0.1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-200.0, 200.0, allow_nan=False), max_size=60))
def test_the_summary_books_a_dip_per_run_of_ticks_below_zero(margins):
    """stability_dips: a landing's rock below zero is one dip however many gait ticks it
    lasts; stability_ticks_below_zero counts the ticks."""
    from itertools import groupby

    from mrowa.cluster.worldloop import Stats
    stats = Stats()
    for m in margins:
        stats.book_margin(m)
    runs = [below for below, _ in groupby(m < 0.0 for m in margins)]
    assert stats.margin_dips == sum(runs)
    assert stats.margin_ticks_below_zero == sum(m < 0.0 for m in margins)
    assert stats.margin_ticks == len(margins)
    assert stats.min_margin_mm == min(margins, default=math.inf)
