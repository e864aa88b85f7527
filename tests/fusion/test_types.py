"""GridSpec: round trips, bounds errors, frames (hypothesis), field checks, the size limit."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarsift.fusion import BayesGrid, DSGrid, GridSpec, Mapper, types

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


# ------------------------------------------------------- grid size limit --


@pytest.mark.parametrize(
    "kw",
    [dict(origin=(0, 0), resolution=np.inf, shape=(2, 2)),
     dict(origin=(0, 0), resolution=-0.1, shape=(2, 2)),
     dict(origin=(0, 0), resolution="0.1", shape=(2, 2)),
     dict(origin=(0, 0), resolution=True, shape=(2, 2)),
     dict(origin=(0, 0), resolution=0.1 + 0j, shape=(2, 2)),
     dict(origin=(0, np.inf), resolution=0.1, shape=(2, 2)),
     dict(origin="12", resolution=0.1, shape=(2, 2)),
     dict(origin=(0, 0, 0), resolution=0.1, shape=(2, 2)),
     dict(origin=None, resolution=0.1, shape=(2, 2)),
     dict(origin=(0, 0), resolution=0.1, shape=(2.5, 2)),
     dict(origin=(0, 0), resolution=0.1, shape=(np.inf, 2)),
     dict(origin=(0, 0), resolution=0.1, shape=(-2, 2)),
     dict(origin=(0, 0), resolution=0.1, shape=(True, 2)),
     dict(origin=(0, 0), resolution=0.1, shape=("2", 2)),
     dict(origin=(0, 0), resolution=0.1, shape=(2,)),
     dict(origin=(0, 0), resolution=0.1, shape=5)],
)
def test_bad_spec_fields(kw):
    with pytest.raises(ValueError, match="GridSpec"):
        GridSpec(**kw)


def test_numpy_fields_are_accepted():
    spec = GridSpec(np.array([1.0, 2.0]), np.float32(0.5), np.array([3, 4]))
    assert spec == GridSpec((1.0, 2.0), 0.5, (3, 4))
    assert GridSpec((0, 0), np.asarray(0.5), (3.0, np.int64(4))).shape == (3, 4)
    assert all(type(v) is int for v in spec.shape)


def test_limit_message_gives_cells_bytes_and_the_way_out(monkeypatch):
    monkeypatch.delenv(types.MAX_GRID_CELLS_ENV, raising=False)
    with pytest.raises(ValueError, match="over the limit") as info:
        GridSpec((0.0, 0.0), 1e-5, (200_000, 200_000))
    msg = str(info.value)
    # 4e10 cells: 4 bytes a float32 layer, 44 a Mapper (hand arithmetic).
    assert "40,000,000,000 cells" in msg
    assert f"{4e10 * 4 / 2**30:,.1f} GiB" in msg
    assert f"{4e10 * types.mapper_bytes_per_cell() / 2**30:,.1f} GiB" in msg
    assert f"{types.MAX_GRID_CELLS:,}" in msg
    assert types.MAX_GRID_CELLS_ENV in msg
    assert "\n" not in msg


def test_limit_is_inclusive_and_read_when_checked(monkeypatch):
    monkeypatch.setenv(types.MAX_GRID_CELLS_ENV, "12")
    assert types.max_grid_cells() == 12
    assert GridSpec((0, 0), 1.0, (3, 4)).shape == (3, 4)
    assert GridSpec((0, 0), 1.0, (1, 12)).shape == (1, 12)
    with pytest.raises(ValueError, match="13 cells"):
        GridSpec((0, 0), 1.0, (1, 13))
    with pytest.raises(ValueError, match="over the limit of 12"):
        GridSpec.from_bounds(0.0, 0.0, 1.3, 1.0, 0.1)  # 10 x 13
    monkeypatch.setenv(types.MAX_GRID_CELLS_ENV, "1e3")
    assert GridSpec((0, 0), 1.0, (10, 100)).shape == (10, 100)
    monkeypatch.delenv(types.MAX_GRID_CELLS_ENV)
    monkeypatch.setattr(types, "MAX_GRID_CELLS", 6)
    assert types.max_grid_cells() == 6
    with pytest.raises(ValueError, match="over the limit of 6"):
        GridSpec((0, 0), 1.0, (2, 4))
    monkeypatch.setattr(types, "MAX_GRID_CELLS", 0)
    with pytest.raises(ValueError, match="MAX_GRID_CELLS must be a positive integer"):
        GridSpec((0, 0), 1.0, (1, 1))


def test_smallest_limit_still_explains_itself(monkeypatch):
    # The message measures a one-cell Mapper, which a limit of 1 still admits.
    monkeypatch.setenv(types.MAX_GRID_CELLS_ENV, "1")
    assert GridSpec((0, 0), 1.0, (1, 1)).shape == (1, 1)
    with pytest.raises(ValueError, match="2 cells, over the limit of 1"):
        GridSpec((0, 0), 1.0, (1, 2))


@pytest.mark.parametrize("raw", ["abc", "0", "-5", "1.5", "nan", "inf"])
def test_bad_limit_variable(monkeypatch, raw):
    monkeypatch.setenv(types.MAX_GRID_CELLS_ENV, raw)
    with pytest.raises(ValueError, match=types.MAX_GRID_CELLS_ENV):
        GridSpec((0, 0), 1.0, (2, 2))


def test_default_limit_admits_the_documented_floor(monkeypatch):
    monkeypatch.delenv(types.MAX_GRID_CELLS_ENV, raising=False)
    # A 100 m x 100 m floor at 1 cm fits (checking the spec allocates nothing);
    # a 10 µm grid of it does not.
    assert GridSpec.from_bounds(0.0, 0.0, 100.0, 100.0, 0.01).shape == (10_000, 10_000)
    with pytest.raises(ValueError, match="over the limit"):
        GridSpec.from_bounds(0.0, 0.0, 100.0, 100.0, 1e-5)


@pytest.mark.parametrize(
    "args",
    [(0.0, 0.0, np.inf, 1.0, 0.1), (np.nan, 0.0, 1.0, 1.0, 0.1), (0.0, 0.0, 1.0, 1.0, 0.0),
     (0.0, 0.0, 1.0, 1.0, np.nan), (0.0, 0.0, 10.0, 10.0, 5e-324),
     (-1e308, -1e308, 1e308, 1e308, 1.0), (1.0, 0.0, 1.0, 1.0, 0.1)],
)
def test_from_bounds_refuses(args):
    with pytest.raises(ValueError, match="GridSpec"):
        GridSpec.from_bounds(*args)


def test_mapper_bytes_per_cell_matches_a_real_mapper():
    # The figure the limit's message quotes, against every array a 3 x 5 Mapper holds.
    per_cell = types.mapper_bytes_per_cell()
    mapper = Mapper(GridSpec((0.0, 0.0), 1.0, (3, 5)))
    held = [v for v in vars(mapper).values() if isinstance(v, np.ndarray)]
    grids = [g for g in vars(mapper).values() if isinstance(g, (BayesGrid, DSGrid))]
    assert len(grids) == 4
    for grid in grids:
        held += [v for v in vars(grid).values() if isinstance(v, np.ndarray)]
    assert sum(a.nbytes for a in held) == per_cell * 15
    # At least the documented layers: float32 log-odds in two Bayes grids,
    # three float32 masses and a float32 conflict in two DS grids.
    assert per_cell >= 2 * 4 + 2 * 16
