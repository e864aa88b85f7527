"""steering_map: which cells of the fused DS map an exploring survey counts as unknown.

Cells are set by hand through the mapper's DS grids (no simulation), so each
cell's masses, and so its ignorance and BetP, are known here. A 7 x 7 grid
seen free everywhere except where a case says otherwise.
"""

import numpy as np

from sonarsift import fusion
from sonarsift.experiment.survey import (
    UNDECIDED_BAND,
    UNDECIDED_IGNORANCE,
    UNKNOWN_IGNORANCE,
    steering_map,
)

SPEC = fusion.GridSpec((0.0, 0.0), 0.1, (7, 7))
FREE = (0.0, 0.5, 3)  # three clear readings
WEAK = (0.05, 0.05, 2)  # weak both ways: most mass still ignorance, BetP 1/2
CONTESTED = (0.45, 0.45, 1)  # strong both ways at once: little ignorance, BetP 1/2


def _mapper(cases):
    """Every cell FREE, except ``cases`` {(row, col): readings (Φ_o, Φ_e, n)}; None: unseen."""
    m = fusion.Mapper(SPEC)
    for r in range(7):
        for c in range(7):
            case = cases.get((r, c), FREE)
            if case is None:
                continue
            po, pe, n = case
            for _ in range(n):
                m.ds_sonar.update_cells(fusion.CellEvidence([r * 7 + c], [po], [pe]))
    return m


def test_unknown_is_ignorance_weak_evidence_or_contest_reaching_the_unexplored():
    m = _mapper({(0, 0): None,  # never observed
                 (1, 1): CONTESTED,  # beside the unobserved cell: a doorway into it
                 (3, 3): CONTESTED,  # inside seen free space: blur, not a frontier
                 (5, 5): WEAK})
    betp, unknown = steering_map(m)
    ign = m.ds_fused()[0][..., 2]
    assert ign[0, 0] >= UNKNOWN_IGNORANCE
    assert ign[5, 5] >= UNDECIDED_IGNORANCE
    for rc in ((1, 1), (3, 3)):
        assert ign[rc] < UNDECIDED_IGNORANCE
    for rc in ((1, 1), (3, 3), (5, 5)):
        assert abs(betp[rc] - 0.5) <= UNDECIDED_BAND
    want = np.zeros(SPEC.shape, bool)
    want[0, 0] = want[1, 1] = want[5, 5] = True
    np.testing.assert_array_equal(unknown, want)
    np.testing.assert_array_equal(betp, fusion.pignistic(m.ds_fused()[0]))


def test_a_contested_band_that_leads_to_the_unexplored_counts_along_its_length():
    # A doorway blurred over three cells: the one touching the unobserved
    # room and the two behind it, connected through each other.
    m = _mapper({(3, 0): None, (3, 1): CONTESTED, (3, 2): CONTESTED, (3, 3): CONTESTED})
    _, unknown = steering_map(m)
    assert unknown[3, :4].all()
    assert unknown.sum() == 4


def test_resolve_range_is_where_a_cone_arc_becomes_as_wide_as_the_chassis():
    # W / (2 tan(α/2)): at that range the arc of a cone of aperture α is W wide.
    import math
    from types import SimpleNamespace

    from sonarsift.experiment.survey import resolve_range

    world = SimpleNamespace(robot_footprint=(-0.265, 0.185, -0.1885, 0.1885),
                            config=SimpleNamespace(sonar_aperture=math.radians(25.0)))
    r = resolve_range(world)
    assert math.isclose(2 * r * math.tan(math.radians(12.5)), 0.377)
    assert math.isclose(r, 0.8503, abs_tol=1e-3)
