"""Occupancy mapping from sonar and SIFT stereo: Bayes and Dempster-Shafer grids and their fusion.

Pure numpy (OpenCV for the SIFT front end only): nothing here imports
``mujoco`` or ``sim``, so a real robot's logs feed it as well as the simulator.
Equation numbers refer to the paper; ``docs/model.md`` gives the corrected
forms implemented here, and ``docs/fusion.md`` the API.
"""

from .bayes import BayesGrid
from .combine import bayes_fuse, belief, ds_combine, pignistic, plausibility, threshold
from .ds import DSGrid
from .io import (
    Recording,
    SavedMaps,
    export_nav2,
    import_nav2,
    load_maps,
    load_recording,
    replay,
    save_maps,
    save_recording,
)
from .mapper import MAP_NAMES, PLANNING_MAPS, Mapper, footprint_cells, planning_map
from .metrics import map_metrics
from .rosbag import is_bag, read_bag, write_bag
from .sonar import BeamEvidence, SonarModel, sonar_evidence, sonar_evidence_dense
from .stereo import StereoConfig, detect_landmarks, landmark_evidence, landmarks_from_frame
from .types import CellEvidence, GridSpec, Landmarks, SonarScan, StereoFrame

__all__ = [
    "MAP_NAMES",
    "PLANNING_MAPS",
    "BayesGrid",
    "BeamEvidence",
    "CellEvidence",
    "DSGrid",
    "GridSpec",
    "Landmarks",
    "Mapper",
    "Recording",
    "SavedMaps",
    "SonarModel",
    "SonarScan",
    "StereoConfig",
    "StereoFrame",
    "bayes_fuse",
    "belief",
    "detect_landmarks",
    "ds_combine",
    "export_nav2",
    "footprint_cells",
    "import_nav2",
    "is_bag",
    "landmark_evidence",
    "landmarks_from_frame",
    "load_maps",
    "load_recording",
    "map_metrics",
    "pignistic",
    "planning_map",
    "plausibility",
    "read_bag",
    "replay",
    "save_maps",
    "save_recording",
    "sonar_evidence",
    "sonar_evidence_dense",
    "threshold",
    "write_bag",
]
