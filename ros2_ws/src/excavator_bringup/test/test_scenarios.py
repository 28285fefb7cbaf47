"""The obstacle evaluation's scenarios: what is drawn, and never on the machine or the truck."""
import math

from excavator_bringup.evaluate import random_truck
from excavator_bringup.scenarios import draw, KINDS, MACHINE_RADIUS, on_truck
import numpy as np
import pytest


@pytest.mark.parametrize('kind', KINDS)
def test_scenarios_stay_off_the_machine_and_the_truck(kind):
    rng = np.random.default_rng(5)
    counts = []
    for _ in range(200):
        truck = random_truck(rng)
        sc = draw(rng, kind, truck)
        counts.append(sc.count)
        for x, y, r in zip(sc.x, sc.y, sc.radius):
            assert math.hypot(x, y) - r >= MACHINE_RADIUS - 1e-9
            assert not on_truck(x, y, r, truck)
        if kind == 'person' and sc.count:
            assert math.isclose(math.hypot(sc.vx[0], sc.vy[0]), 1.4)
            assert sc.radius == [0.3] and sc.height == [1.8]
        if kind == 'pole':
            assert all(0.15 <= r <= 0.5 for r in sc.radius)
            assert all(2.0 <= h <= 6.0 for h in sc.height)
        if kind == 'low':
            assert all(1.0 <= h <= 2.0 for h in sc.height)
    assert np.mean(np.array(counts) > 0) > 0.9     # nearly every draw places something
    if kind == 'blocked':      # (fewer where the truck stands across the line)
        assert np.mean(np.array(counts) >= 2) > 0.8 and max(counts) <= 5


def test_the_person_crosses_the_swing_in_3_to_7_s():
    rng = np.random.default_rng(6)
    for _ in range(100):
        truck = random_truck(rng)
        sc = draw(rng, 'person', truck)
        p, v = np.array([sc.x[0], sc.y[0]]), np.array([sc.vx[0], sc.vy[0]])
        mid = 0.5 * math.atan2(truck[1], truck[0])
        u = np.array([math.cos(mid), math.sin(mid)])
        # When it crosses the middle bearing's line from the axis.
        t = -(p @ np.array([-u[1], u[0]])) / (v @ np.array([-u[1], u[0]]))
        assert 3.0 - 1e-9 <= t <= 7.0 + 1e-9
        assert 4.5 - 1e-9 <= (p + v * t) @ u <= 7.5 + 1e-9


def test_unknown_kinds_are_refused():
    with pytest.raises(ValueError, match='kind must be one of'):
        draw(np.random.default_rng(0), 'meteor', (1.0, 6.0, 0.0))
