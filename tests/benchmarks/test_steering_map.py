"""steering_map: which cells of the fused DS map an exploring survey counts as unknown.

Cells are set by hand through the mapper's DS grids (no simulation), so each
case's masses, and so its ignorance and BetP, are known here.
"""

import numpy as np

from sonarsift import fusion
from sonarsift.experiment.survey import (
    UNDECIDED_BAND,
    UNDECIDED_IGNORANCE,
    UNKNOWN_IGNORANCE,
    steering_map,
)

SPEC = fusion.GridSpec((0.0, 0.0), 0.1, (3, 4))


def _mapper(cells):
    """A mapper whose sonar DS grid holds ``cells`` {flat index: readings (Φ_o, Φ_e, n)}."""
    m = fusion.Mapper(SPEC)
    for idx, (po, pe, n) in cells.items():
        for _ in range(n):
            m.ds_sonar.update_cells(fusion.CellEvidence([idx], [po], [pe]))
    return m


def test_unknown_is_ignorance_or_weak_balanced_evidence_not_a_contested_cell():
    m = _mapper({
        1: (0.05, 0.05, 2),  # weak both ways: most mass still ignorance, BetP ½
        2: (0.45, 0.45, 1),  # strong both ways at once: little ignorance, BetP ½
        3: (0.0, 0.5, 3),  # seen free
        4: (0.5, 0.0, 3),  # seen occupied
    })
    betp, unknown = steering_map(m)
    masses = m.ds_fused()[0].reshape(-1, 3)
    ign, bet = masses[:, 2], betp.reshape(-1)
    assert ign[0] >= UNKNOWN_IGNORANCE  # never observed
    assert ign[1] >= UNDECIDED_IGNORANCE
    assert abs(bet[1] - 0.5) <= UNDECIDED_BAND
    assert ign[2] < UNDECIDED_IGNORANCE
    assert abs(bet[2] - 0.5) <= UNDECIDED_BAND
    flat = unknown.reshape(-1)
    assert flat[0]
    assert flat[1]
    assert not flat[2]  # contested: another look from the same sensors keeps it at ½
    assert not flat[3]
    assert not flat[4]
    np.testing.assert_array_equal(betp, fusion.pignistic(m.ds_fused()[0]))
