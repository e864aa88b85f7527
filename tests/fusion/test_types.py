"""GridSpec: round trips, bounds errors, frames (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sonarsift.fusion import GridSpec

SPEC = GridSpec(origin=(-2.0, 1.0), resolution=0.25, shape=(8, 12))


def test_row_is_y_col_is_x():
    # Hand-computed: x = -2 + 0.25*5.5 -> col 5, y = 1 + 0.25*2.5 -> row 2.
    r, c = SPEC.world_to_cell(-2 + 0.25 * 5.5, 1 + 0.25 * 2.5)
    assert (int(r), int(c)) == (2, 5)
    x, y = SPEC.cell_to_world(2, 5)
    assert (float(x), float(y)) == pytest.approx((-2 + 5.5 * 0.25, 1 + 2.5 * 0.25))
    assert SPEC.extent == (-2.0, 1.0, 1.0, 3.0)


def test_off_grid_raises_and_check_false_does_not_wrap():
    with pytest.raises(ValueError, match="outside the grid"):
        SPEC.world_to_cell(1.0, 2.0)  # x == xmax is outside (half-open)
    with pytest.raises(ValueError, match="NaN"):
        SPEC.world_to_cell(np.nan, 2.0)
    r, c = SPEC.world_to_cell([-2.1, 1.2], [2.0, 2.0], check=False)
    assert c[0] == -1
    assert c[1] == 12
    assert not SPEC.in_bounds(r, c).any()


@pytest.mark.parametrize(
    "kw",
    [dict(origin=(0, 0), resolution=0.0, shape=(2, 2)),
     dict(origin=(0, 0), resolution=0.1, shape=(0, 2)),
     dict(origin=(np.nan, 0), resolution=0.1, shape=(2, 2))],
)
def test_bad_spec(kw):
    with pytest.raises(ValueError, match="GridSpec"):
        GridSpec(**kw)


def test_from_bounds_covers_box():
    s = GridSpec.from_bounds(0.0, 0.0, 1.01, 0.5, 0.1)
    assert s.shape == (5, 11)
    assert s.extent[1] >= 1.01


@settings(max_examples=60, deadline=None)
@given(
    res=st.floats(0.01, 1.0),
    ox=st.floats(-50, 50),
    oy=st.floats(-50, 50),
    rows=st.integers(1, 50),
    cols=st.integers(1, 50),
    data=st.data(),
)
def test_round_trip(res, ox, oy, rows, cols, data):
    spec = GridSpec((ox, oy), res, (rows, cols))
    r = data.draw(st.integers(0, rows - 1))
    c = data.draw(st.integers(0, cols - 1))
    x, y = spec.cell_to_world(r, c)
    assert spec.contains(x, y)
    rr, cc = spec.world_to_cell(x, y)
    assert (int(rr), int(cc)) == (r, c)
    # Any point inside a cell maps back to it.
    fx, fy = data.draw(st.floats(0.05, 0.95)), data.draw(st.floats(0.05, 0.95))
    rr, cc = spec.world_to_cell(ox + (c + fx) * res, oy + (r + fy) * res)
    assert (int(rr), int(cc)) == (r, c)
