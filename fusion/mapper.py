"""The mapper: per-sensor Bayes and DS grids fed from one stream, fused on request."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .bayes import BayesGrid
from .combine import _check_t_o, bayes_fuse, ds_combine, pignistic
from .ds import DSGrid
from .sonar import SonarModel, apply_scan
from .types import GridSpec, Landmarks, SonarScan, StereoFrame

if TYPE_CHECKING:  # fusion.stereo is written separately and imported lazily
    from .stereo import StereoConfig

__all__ = ["Mapper"]

_SENSORS = ("sonar", "sift", "fused")


class Mapper:
    """Sonar and SIFT grids for both methods, built from the same measurements.

    Keeps four grids: ``bayes_sonar`` and ``ds_sonar`` (fed by
    :meth:`add_scan`; one evidence computation feeds both), ``bayes_sift``
    and ``ds_sift`` (fed by :meth:`add_landmarks`). Fused maps are computed on
    request: Bayes by eqs. (4)–(5) (:func:`~fusion.bayes_fuse`), DS by
    Dempster's rule between the two sensor mass grids
    (:func:`~fusion.ds_combine`). Deterministic: the same inputs in the same
    order give bit-identical grids.

    Parameters
    ----------
    spec : GridSpec
        Geometry of every grid.
    sonar_model : SonarModel, optional
        Sonar inverse model; default ``SonarModel()``.
    stereo_config : StereoConfig, optional
        Passed to ``fusion.stereo`` (``None``: its defaults).
    t_o : float
        Threshold of eq. (4) for the Bayes fusion, ½ < T_o ≤ 1. The paper gives no
        value; the default 0.9 means "one sensor is at least 90 % sure" before
        rule 1 declares the cell occupied. With the grids clamped to
        P ≤ 0.97 (OctoMap), T_o ≥ 0.97 would disable rule 1, while a low T_o
        such as 0.6 turns every faint hint of either sensor into certainty
        (on the built-in office survey it raised the fused map's Brier score
        from 0.28 to 0.33; see docs/fusion.md).
    """

    def __init__(
        self,
        spec: GridSpec,
        *,
        sonar_model: SonarModel | None = None,
        stereo_config: StereoConfig | None = None,
        t_o: float = 0.9,
    ) -> None:
        if not isinstance(spec, GridSpec):
            raise ValueError(f"Mapper needs a GridSpec, got {type(spec).__name__}")
        if sonar_model is not None and not isinstance(sonar_model, SonarModel):
            raise ValueError(f"sonar_model must be a SonarModel, got {type(sonar_model).__name__}")
        self.spec = spec
        self.sonar_model = sonar_model if sonar_model is not None else SonarModel()
        self.stereo_config = stereo_config
        self.t_o = _check_t_o(t_o)
        self.bayes_sonar = BayesGrid(spec)
        self.bayes_sift = BayesGrid(spec)
        self.ds_sonar = DSGrid(spec)
        self.ds_sift = DSGrid(spec)

    def add_scan(self, scan: SonarScan) -> int:
        """Apply a sonar scan to ``bayes_sonar`` and ``ds_sonar`` (one pass, shared evidence).

        Returns the number of cell evidences applied to each grid.
        """
        return apply_scan(scan, self.sonar_model, self.spec, bayes=self.bayes_sonar,
                          ds=self.ds_sonar)

    def add_landmarks(self, lm: Landmarks) -> None:
        """Apply landmarks to ``bayes_sift`` and ``ds_sift`` via ``fusion.landmark_evidence``."""
        from .stereo import landmark_evidence

        if not isinstance(lm, Landmarks):
            raise ValueError(f"expected Landmarks, got {type(lm).__name__}")
        ev = landmark_evidence(lm, self.spec, self.stereo_config)
        self.bayes_sift.update_cells(ev)
        self.ds_sift.update_cells(ev)

    def add_stereo(self, frame: StereoFrame) -> Landmarks:
        """Detect landmarks (``fusion.landmarks_from_frame``), apply and return them."""
        from .stereo import landmarks_from_frame

        lm = landmarks_from_frame(frame, self.stereo_config)
        self.add_landmarks(lm)
        return lm

    def bayes_fused(self) -> np.ndarray:
        """``(H, W)`` float32 fused P(occupied), eqs. (4)–(5) with rule 1."""
        return bayes_fuse(self.bayes_sonar.prob(), self.bayes_sift.prob(), self.t_o)

    def ds_fused(self) -> tuple[np.ndarray, np.ndarray]:
        """Dempster's rule between ``ds_sonar`` and ``ds_sift``: ``(masses (H,W,3), K (H,W))``.

        MODEL.md eqs. (11)–(12) corrected, via :func:`~fusion.ds_combine`
        (Yager's rule where the two grids are in total conflict, K = 1).
        """
        return ds_combine(self.ds_sonar.masses, self.ds_sift.masses)

    def maps(self) -> dict[str, np.ndarray]:
        """Every map as ``(H, W)`` float32.

        Keys: "bayes_sonar", "bayes_sift", "bayes_fused" (P(occupied));
        "ds_sonar", "ds_sift", "ds_fused" (BetP(o) = m_o + m_oe/2, MODEL.md
        Fig. 9); "ds_m_o", "ds_m_e",
        "ds_m_oe" (masses of the fused DS map) and "ds_conflict" (the K of
        the sonar-vs-SIFT combination, in [0, 1]; the per-grid accumulated
        conflict layers are ``ds_sonar.conflict`` and ``ds_sift.conflict``).
        """
        m, k = self.ds_fused()
        return {
            "bayes_sonar": self.bayes_sonar.prob(),
            "bayes_sift": self.bayes_sift.prob(),
            "bayes_fused": self.bayes_fused(),
            "ds_sonar": self.ds_sonar.pignistic(),
            "ds_sift": self.ds_sift.pignistic(),
            "ds_fused": pignistic(m),
            "ds_m_o": m[..., 0].copy(),
            "ds_m_e": m[..., 1].copy(),
            "ds_m_oe": m[..., 2].copy(),
            "ds_conflict": k,
        }

    def observed(self, sensors: str = "fused") -> np.ndarray:
        """``(H, W)`` bool: cells with any evidence from "sonar", "sift" or either ("fused")."""
        if sensors == "sonar":
            return self.bayes_sonar.observed
        if sensors == "sift":
            return self.bayes_sift.observed
        if sensors == "fused":
            return self.bayes_sonar.observed | self.bayes_sift.observed
        raise ValueError(f"sensors must be one of {_SENSORS}, got {sensors!r}")
