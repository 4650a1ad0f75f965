"""The map type itself (`DrivableMap`) and burning geometry into it (`rasterize`)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mpbench.maps.raster import DrivableMap
from mpbench.maps.rasterize import burn_polygons, burn_segments, polyline_segments


def rotated(theta: float = 0.4, scale: float = 2.0) -> DrivableMap:
    """A 40 x 30 map, 0.5 m pixels, rotated by `theta` and shifted; pixel (v, u) drivable where
    (u + v) % 3 == 0."""
    c, s = np.cos(theta), np.sin(theta)
    m = np.array([[scale * c, scale * s, 7.0], [-scale * s, scale * c, -3.0], [0, 0, 1]])
    vv, uu = np.mgrid[0:30, 0:40]
    return DrivableMap(city="PIT", raster=(uu + vv) % 3 == 0, city_to_pixel=m)


def test_pixel_city_inverse():
    m = rotated()
    xy = np.random.default_rng(0).uniform(-50, 50, (100, 2))
    np.testing.assert_allclose(m.to_city(m.to_pixel(xy)), xy, atol=1e-9)
    np.testing.assert_allclose(m.to_pixel(m.to_city(xy)), xy, atol=1e-9)
    assert m.resolution == pytest.approx(0.5)


def test_contains_pixel_centres():
    m = rotated()
    rows, cols = np.mgrid[0:30, 0:40]
    centres = m.pixel_centres(rows.ravel(), cols.ravel())
    np.testing.assert_array_equal(m.contains(centres), m.raster.ravel())
    assert m.covers(centres).all()


def test_contains_off_raster_and_nan():
    m = DrivableMap(city="X", raster=np.ones((4, 5), bool), city_to_pixel=np.eye(3))
    pts = np.array([[0.5, 0.5], [4.99, 3.99], [-0.01, 1], [5.0, 1], [1, 4.0], [np.nan, 1]])
    np.testing.assert_array_equal(m.contains(pts), [True, True, False, False, False, False])
    np.testing.assert_array_equal(m.covers(pts), [True, True, False, False, False, False])
    assert m.contains(np.array([2.0, 2.0])).shape == ()  # one point, no batch axis
    assert m.contains(np.zeros((3, 0, 2))).shape == (3, 0)


def test_infinite_points_are_off_the_map_quietly():
    m = DrivableMap(city="X", raster=np.ones((4, 5), bool), city_to_pixel=np.eye(3))
    inf = np.array([[np.inf, 0.0], [0.0, -np.inf], [np.nan, np.nan]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not m.contains(inf).any() and not m.covers(inf).any()


def test_crop_keeps_values_and_frame():
    m = rotated()
    centre = m.pixel_centres(np.array([15]), np.array([20]))[0]
    sub = m.crop(centre, 4.0)
    assert sub.resolution == pytest.approx(m.resolution) and sub.city == m.city
    rng = np.random.default_rng(1)
    pts = centre + rng.uniform(-4, 4, (2000, 2))
    np.testing.assert_array_equal(sub.contains(pts), m.contains(pts))
    assert sub.covers(pts).all()
    # the crop's transform is the map's, shifted by whole pixels
    shift = sub.to_pixel(pts) - m.to_pixel(pts)
    np.testing.assert_allclose(shift, np.round(shift[:1]).repeat(len(pts), 0), atol=1e-9)


def test_crop_past_the_edge_is_not_drivable():
    m = DrivableMap(city="X", raster=np.ones((10, 10), bool), city_to_pixel=np.eye(3))
    sub = m.crop(np.array([0.0, 0.0]), 3.0)
    assert sub.shape == (6, 6)
    assert sub.contains(np.array([1.0, 1.0])) and not sub.contains(np.array([-1.0, 1.0]))
    assert sub.raster.sum() == 9


def test_crop_centerlines():
    line = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    m = DrivableMap.empty("X", (-30, -30, 30, 30), 1.0, centerlines=(line, line[2:]))
    sub = m.crop(np.array([4.0, 0.0]), 6.0)
    assert len(sub.centerlines) == 1
    np.testing.assert_array_equal(sub.centerlines[0], line[:3])


def test_crop_splits_a_line_that_leaves_and_returns():
    u_turn = np.array([[0.0, 0.0], [8.0, 0.0], [20.0, 0.0], [20.0, 2.0], [8.0, 2.0], [0.0, 2.0]])
    m = DrivableMap.empty("X", (-30, -30, 30, 30), 1.0, centerlines=(u_turn,))
    sub = m.crop(np.array([4.0, 1.0]), 5.0)
    assert len(sub.centerlines) == 2


def test_bounds_and_empty():
    m = DrivableMap.empty("X", (100.0, -20.0, 130.0, 0.0), 0.5)
    assert m.shape == (40, 60) and not m.raster.any() and m.drivable_share() == 0.0
    assert m.bounds() == pytest.approx((100.0, -20.0, 130.0, 0.0))
    assert m.covers(np.array([[100.0, -20.0], [129.99, -0.01]])).all()
    assert not m.covers(np.array([[99.99, -10.0], [130.0, -10.0], [110.0, 0.0]])).any()
    b = rotated(theta=np.pi / 2, scale=1.0).bounds()  # 90 degrees: x spans 30 px, y 40
    assert b[2] - b[0] == pytest.approx(30) and b[3] - b[1] == pytest.approx(40)


@pytest.mark.parametrize("res", [0.0, -0.5])
def test_empty_rejects_non_positive_resolution(res):
    with pytest.raises(ValueError, match="resolution"):
        DrivableMap.empty("X", (0, 0, 10, 10), res)


def test_raster_must_be_2d():
    with pytest.raises(ValueError, match="2-D"):
        DrivableMap(city="X", raster=np.zeros((2, 2, 2), bool), city_to_pixel=np.eye(3))


@pytest.mark.parametrize("hw", [0.5, 2.0])
def test_burn_segments_area(hw):
    res, length = 0.05, 20.0
    m = DrivableMap.empty("X", (-10, -10, 30, 20), res)
    a, b = np.array([3.0, 1.0]), np.array([3.0 + length * 0.8, 1.0 + length * 0.6])
    burn_segments(m, np.array([[a, b]]), hw)
    expected = 2 * hw * length + np.pi * hw**2
    assert m.raster.sum() * res**2 == pytest.approx(expected, rel=0.01)
    assert m.contains(np.array([(a + b) / 2, a - [0, hw * 0.99]])).all()
    assert not m.contains(np.array([a - [0, hw * 1.05], b + np.array([0.8, 0.8]) * hw])).any()


def test_burn_segments_point_and_polyline():
    m = DrivableMap.empty("X", (-5, -5, 5, 5), 0.01)
    burn_segments(m, np.array([[[0.0, 0.0], [0.0, 0.0]]]), 1.0)  # a zero-length segment: a disc
    assert m.raster.sum() * 1e-4 == pytest.approx(np.pi, rel=0.01)
    segs = polyline_segments([np.array([[0, 0], [1, 0], [1, 1]]), np.zeros((1, 2))])
    assert segs.shape == (2, 2, 2)
    assert polyline_segments([]).shape == (0, 2, 2)


@pytest.mark.parametrize("hw", [0.0, -1.0])
def test_burn_segments_rejects_non_positive_half_width(hw):
    m = DrivableMap.empty("X", (0, 0, 10, 10), 1.0)
    with pytest.raises(ValueError, match="half-width"):
        burn_segments(m, np.array([[[1.0, 1.0], [5.0, 5.0]]]), hw)


def test_burn_polygons_area():
    res = 0.1
    m = DrivableMap.empty("X", (0, 0, 50, 50), res)
    rect = np.array([[10.03, 5.02], [30.03, 5.02], [30.03, 17.02], [10.03, 17.02]])
    tri = np.array([[40.0, 40.0], [48.0, 40.0], [40.0, 46.0], [40.0, 40.0]])  # closed ring
    burn_polygons(m, [rect, tri, rect[:2], np.array([[-100.0, -100], [-90, -100], [-90, -90]])])
    assert m.raster.sum() * res**2 == pytest.approx(20 * 12 + 24, rel=0.01)
    assert m.contains(np.array([[20.0, 10.0], [41.0, 41.0]])).all()
    assert not m.contains(np.array([[9.9, 10.0], [20.0, 17.2], [47.0, 45.0]])).any()


def test_burn_polygons_pixel_centre_rule():
    """A pixel is drivable exactly when its centre is inside a polygon."""
    m = DrivableMap.empty("X", (0, 0, 10, 10), 1.0)
    burn_polygons(m, [np.array([[0.4, 0.4], [2.6, 0.4], [2.6, 1.6], [0.4, 1.6]])])
    expected = np.zeros((10, 10), bool)
    expected[0:2, 0:3] = True  # centres 0.5..2.5 x 0.5..1.5
    np.testing.assert_array_equal(m.raster, expected)
