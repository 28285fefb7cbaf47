"""Fitting a dig's depth to a fill (no ROS): the predicted cut, the bisection, the scaling."""
import math

from excavator_dmp_planner.dig import (bucket_rotation, field_from_map, fit_depth, PileMapState,
                                       predict_fill, scaled_weights, surface_at)
import numpy as np
import pytest


def _layer(height: float = 1.0) -> PileMapState:
    """A flat layer of soil `height` m thick over x 5..11, y -3..3 m (0.2 m cells)."""
    xs, ys = 5.0 + 0.2 * np.arange(31), -3.0 + 0.2 * np.arange(31)
    return PileMapState(0.0, xs[0], ys[0], 0.2, np.full((len(ys), len(xs)), height))


def _drag(depth: float, n: int = 60) -> np.ndarray:
    """Pivot poses of a drag towards the machine along x at y 0, the bucket's mouth facing the
    machine (q = 1.6 rad: the chord pointing down), its lowest point `depth` m into the layer."""
    x = np.linspace(9.5, 7.0, n)
    q = np.full(n, 1.6)
    # The box's lowest corner is the tip (1.5 m along the chord, pointing down).
    z = 1.0 - depth + 1.57 * np.sin(q)
    return np.column_stack([x, np.zeros(n), z, q])


def test_the_bucket_frame_turns_with_the_swing_and_pitches_down():
    r = bucket_rotation(0.0, 5.0, 0.0)    # swung 90 deg: x along +y
    np.testing.assert_allclose(r[:, 0], [0.0, 1.0, 0.0], atol=1e-12)
    r = bucket_rotation(5.0, 0.0, math.pi / 2)   # pitched 90 deg: x pointing down
    np.testing.assert_allclose(r[:, 0], [0.0, 0.0, -1.0], atol=1e-12)


def test_a_deeper_drag_is_predicted_to_take_more_up_to_the_capacity():
    takes = [predict_fill(_drag(d), field_from_map(_layer(), 1600.0), 1840.0)
             for d in (0.05, 0.15, 0.3, 1.0)]
    assert takes[0] < takes[1] < takes[2] <= 1840.0
    assert takes[3] == pytest.approx(1840.0)
    # A drag above the layer takes nothing.
    assert predict_fill(_drag(-0.2), field_from_map(_layer(), 1600.0), 1840.0) == 0.0


def test_unseen_cells_are_filled_in_from_their_neighbours():
    pile = _layer()
    pile.heights[:, 10:20] = np.nan
    field = field_from_map(pile, 1600.0)
    assert field.surface(8.0, 0.0) == pytest.approx(1.0)
    assert surface_at(pile, 8.0, 0.0) == (0.0, False)
    assert surface_at(pile, 5.0, 0.0) == (pytest.approx(1.0), True)


def test_the_bisection_finds_the_scale_that_fills_as_asked():
    def predict(k):   # a fill growing with the depth scale, saturating at the capacity
        return min(1840.0, 900.0 * k)
    fit = fit_depth(predict, 1600.0)
    assert abs(predict(fit.scale) - 1600.0) <= 40.0 and fit.tries <= 14
    assert fit_depth(predict, 100.0).scale == pytest.approx(0.2)    # below the range: the end
    assert fit_depth(predict, 1900.0).scale == pytest.approx(2.5)


def test_scaling_one_dimension_of_the_weights_leaves_the_others():
    w = np.arange(12.0).reshape(4, 3)
    out = scaled_weights(w, 2, 0.5)
    np.testing.assert_allclose(out[2], w[2] * 0.5)
    np.testing.assert_allclose(np.delete(out, 2, axis=0), np.delete(w, 2, axis=0))
    assert out is not w and w[2, 0] == 6.0
