"""The markers' geometry: the truck posed by the estimate, the goal, the paths."""
import math
from types import SimpleNamespace

from builtin_interfaces.msg import Time
from excavator_perception.truck_model import TruckModel
from excavator_viz import markers as mk
import numpy as np
import pytest
from visualization_msgs.msg import Marker

STAMP = Time(sec=3, nanosec=5)


def _quat_yaw(m) -> float:
    return mk.yaw_of(m.pose.orientation)


def test_each_truck_geom_is_drawn_where_the_estimate_puts_it():
    box = SimpleNamespace(kind=mk.BOX, size=np.array([1.0, 0.5, 0.25]),
                          pos=np.array([2.0, 0.0, 1.0]), rot=np.eye(3))
    wheel = SimpleNamespace(kind=mk.CYLINDER, size=np.array([0.5, 0.2, 0.0]),
                            pos=np.array([0.0, 1.0, 0.5]), rot=np.eye(3))
    out = mk.truck_markers([box, wheel], (1.0, 6.0, math.pi / 2), 'base_link', STAMP)
    assert [m.type for m in out] == [Marker.CUBE, Marker.CYLINDER]
    p = out[0].pose.position
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 8.0, 1.0))  # x along the truck -> +y
    assert (out[0].scale.x, out[0].scale.y, out[0].scale.z) == pytest.approx((2.0, 1.0, 0.5))
    assert _quat_yaw(out[0]) == pytest.approx(math.pi / 2)
    w = out[1].pose.position
    assert (w.x, w.y) == pytest.approx((0.0, 6.0))
    assert out[1].scale.x == pytest.approx(1.0) and out[1].scale.z == pytest.approx(0.4)
    assert all(m.header.frame_id == 'base_link' and m.header.stamp == STAMP for m in out)
    assert len({(m.ns, m.id) for m in out}) == 2


def test_the_model_truck_and_its_bed():
    truck = TruckModel()
    out = mk.truck_markers(truck.geoms, (0.0, 0.0, 0.0), 'base_link', STAMP)
    assert len(out) == len(truck.geoms) >= 6
    bed = mk.bed_marker(truck.bed_inside, truck.wall_top, (1.0, 6.0, 0.0), 'base_link', STAMP)
    xs = [pt.x for pt in bed.points]
    ys = [pt.y for pt in bed.points]
    assert len(bed.points) == 5 and bed.points[0] == bed.points[-1]
    assert min(xs) == pytest.approx(1.0 + truck.bed_inside[0][0])
    assert max(ys) == pytest.approx(6.0 + truck.bed_inside[1][1])
    assert all(pt.z == pytest.approx(truck.wall_top) for pt in bed.points)


def test_the_goal_arrow_points_along_the_bucket_pitch():
    sphere, arrow = mk.goal_markers((0.0, 5.0, 4.0, 0.0), 'base_link', STAMP)
    assert sphere.type == Marker.SPHERE and arrow.type == Marker.ARROW
    a, b = arrow.points
    assert (b.x - a.x, b.y - a.y, b.z - a.z) == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    _, arrow = mk.goal_markers((5.0, 0.0, 4.0, math.pi / 2), 'base_link', STAMP)
    a, b = arrow.points
    assert (b.x - a.x, b.z - a.z) == pytest.approx((0.0, -1.0), abs=1e-12)  # straight down


def test_plan_positions_and_their_errors():
    flat = [1.0, 2.0, 3.0, 0.5, 4.0, 5.0, 6.0, 0.6]
    xyz = mk.plan_positions(flat, ['x', 'y', 'z', 'q'])
    assert xyz.tolist() == [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    with pytest.raises(ValueError, match='do not fill'):
        mk.plan_positions(flat[:-1], ['x', 'y', 'z', 'q'])
    with pytest.raises(ValueError, match='lacks dims'):
        mk.plan_positions(flat, ['a', 'b', 'c', 'd'])
    line = mk.path_marker('planned_path', xyz, mk.PLANNED_RGBA, 'base_link', STAMP)
    assert line.type == Marker.LINE_STRIP and len(line.points) == 2


def test_the_executed_path_starts_with_the_plan_and_is_thinned():
    path = mk.ExecutedPath(min_step=0.1)
    assert not path.add(0.0, np.zeros(3))  # no plan yet
    path.restart(10.0)
    assert not path.add(9.99, np.zeros(3))  # before the plan started
    assert path.add(10.0, np.zeros(3))
    assert not path.add(10.01, np.array([0.05, 0.0, 0.0]))
    assert path.add(10.02, np.array([0.2, 0.0, 0.0]))
    assert len(path.points) == 2
    path.restart(20.0)
    assert path.points == []
