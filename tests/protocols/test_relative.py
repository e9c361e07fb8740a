"""The update law, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.relative import inverse_variance_weight, update, update_batch


def test_hand_computed_update() -> None:
    # x_u = 1, w_uu = 1; neighbours (w, x_v, ζ_uv): (1, 2, 0.5), (2, -1, 3)
    assert update(1.0, 1.0, [(1.0, 2.0, 0.5), (2.0, -1.0, 3.0)]) == pytest.approx((1 + 2.5 + 2 * 2) / 4)
    assert update(0.0, 1.0, [(1.0, 0.0, 1.0)]) == pytest.approx(0.5)


def test_no_neighbours_keeps_the_estimate() -> None:
    assert update(0.123, 1.0, []) == 0.123


def test_only_weight_ratios_matter() -> None:
    nb = [(1.0, 2.0, 0.5), (3.0, -1.0, 3.0)]
    scaled = [(7.5 * w, x, z) for w, x, z in nb]
    assert update(1.0, 2.0, nb) == pytest.approx(update(1.0, 15.0, scaled), rel=1e-15)


def test_batch_matches_scalar_and_holds_references() -> None:
    x = np.array([0.0, 1.0, 2.0, 3.0])
    src = np.array([1, 0, 2, 1])
    dst = np.array([0, 1, 1, 2])
    zeta = np.array([0.1, -0.1, 0.4, -0.4])
    w = np.array([1.0, 2.0, 1.0, 1.0])
    out = update_batch(x, src, dst, zeta, w, np.ones(4), np.array([True, False, False, False]))
    assert out[0] == 0.0  # reference
    assert out[1] == pytest.approx(update(1.0, 1.0, [(2.0, 0.0, -0.1), (1.0, 2.0, 0.4)]))
    assert out[2] == pytest.approx(update(2.0, 1.0, [(1.0, 1.0, -0.4)]))
    assert out[3] == 3.0  # no measurement


def test_inverse_variance_weight() -> None:
    assert inverse_variance_weight(0, 1, 0.25) == 4.0
    assert inverse_variance_weight(0, 1, float("nan")) == 1.0
