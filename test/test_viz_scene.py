"""The RViz / Foxglove scene without ROS (tier 1): primitives, fence edges, path trails."""

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError, ShapeError
from slungload_ros.io.viz_scene import PRIMITIVE_IDS, PathTrail, VizScene, box_edges


def _by_name(prims):
    return {p.name: p for p in prims}


def test_every_primitive_has_its_stable_id_and_is_hidden_until_its_input_comes():
    prims = VizScene().primitives()
    assert [p.id for p in prims] == sorted(PRIMITIVE_IDS.values())
    assert not any(p.visible for p in prims)


def test_the_cable_runs_from_the_quadrotor_to_the_load():
    quad, load = [0.3, -0.2, 1.1], [0.35, -0.18, -0.02]
    p = _by_name(VizScene().primitives(quad, None, load, [1, 2, 1], [1.5, 1.0, 1.0]))
    assert p['quad'].visible and p['quad'].position == pytest.approx(quad)
    assert p['load'].position == pytest.approx(load)
    assert p['cable'].points == (pytest.approx(tuple(quad)), pytest.approx(tuple(load)))
    assert p['set_point'].position == pytest.approx((1, 2, 1))
    assert p['target'].position == pytest.approx((1.5, 1.0, 1.0))
    # Without the load there is no cable to draw.
    assert not _by_name(VizScene().primitives(quad))['cable'].visible


def test_the_quadrotor_box_takes_the_normalised_mocap_attitude():
    q = np.array([0.0, 0.0, np.sin(0.3), np.cos(0.3)]) * 2.0
    p = _by_name(VizScene().primitives([0, 0, 1], q))['quad']
    assert p.orientation == pytest.approx(tuple(q / 2.0))
    assert np.linalg.norm(p.orientation) == pytest.approx(1.0)
    # A zero or non-finite quaternion is no attitude: level, not NaN.
    assert _by_name(VizScene().primitives([0, 0, 1], [0, 0, 0, 0]))['quad'].orientation == \
        (0.0, 0.0, 0.0, 1.0)


def test_a_non_finite_position_hides_its_part_and_a_wrong_shape_names_it():
    p = _by_name(VizScene().primitives([np.nan, 0, 1], None, [0, 0, 0]))
    assert not p['quad'].visible and not p['cable'].visible and p['load'].visible
    with pytest.raises(ShapeError, match=r'load.*\(2,\)'):
        VizScene().primitives([0, 0, 1], None, [0, 0])


def test_the_fence_is_the_twelve_edges_of_its_box():
    lo, hi = np.array([-2.5, -2.5, 0.7]), np.array([2.5, 2.5, 2.0])
    pts = np.array(box_edges(lo, hi))
    assert pts.shape == (24, 3)
    edges = pts.reshape(12, 2, 3)
    # Each edge is parallel to one axis, and each axis has four edges of the box's length.
    axis = np.argmax(np.abs(edges[:, 1] - edges[:, 0]), axis=1)
    assert np.bincount(axis).tolist() == [4, 4, 4]
    lengths = np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1)
    assert sorted(set(np.round(lengths, 9))) == sorted(set(np.round(hi - lo, 9)))
    assert np.all((pts >= lo) & (pts <= hi))
    scene = VizScene()
    assert not _by_name(scene.primitives())['fence'].visible
    scene.set_fence(lo, hi)
    assert _by_name(scene.primitives())['fence'].points == box_edges(lo, hi)


@pytest.mark.parametrize('lo, hi', [([0, 0, 2], [1, 1, 1]), ([0, 0, np.inf], [1, 1, 1])])
def test_a_fence_that_is_not_a_box_is_refused(lo, hi):
    with pytest.raises(ParameterError, match='not a box'):
        VizScene().set_fence(lo, hi)


def test_a_bad_size_is_refused_with_its_name():
    with pytest.raises(ParameterError, match='load_size_m'):
        VizScene(load_size_m=0.0)


def test_the_path_grows_by_distance_and_keeps_the_newest_points():
    trail = PathTrail(min_step_m=0.05, max_points=4)
    assert trail.add(0.0, [0, 0, 1])
    assert not trail.add(0.1, [0.01, 0, 1])        # closer than a step: skipped
    for i in range(1, 6):
        assert trail.add(0.1 * i, [0.1 * i, 0, 1])
    pts = trail.points
    assert len(pts) == 4
    assert [p[1][0] for p in pts] == pytest.approx([0.2, 0.3, 0.4, 0.5])
    assert not trail.add(1.0, [np.nan, 0, 1])
    trail.clear()
    assert len(trail) == 0


def test_a_path_refuses_bad_limits():
    with pytest.raises(ParameterError, match='max_points'):
        PathTrail(max_points=1)
    with pytest.raises(ParameterError, match='min_step_m'):
        PathTrail(min_step_m=-1.0)
