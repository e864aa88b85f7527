"""Occupancy mapping from sonar and SIFT stereo: Bayes and Dempster-Shafer grids and their fusion.

Pure numpy (OpenCV for the SIFT front end only): nothing here imports
``mujoco`` or ``sim``, so a real robot's logs feed it as well as the simulator.
Equation numbers refer to the paper; ``docs/model.md`` gives the corrected
forms implemented here, and ``docs/fusion.md`` the API.
"""

from .bayes import BayesGrid
from .calibration import SonarBins, SonarCalibration, default_sonar_calibration
from .combine import (
    BAYES_RULES,
    DS_RULES,
    FusionConfig,
    bayes_fuse,
    belief,
    discount,
    discounted_combine,
    ds_combine,
    logodds_fuse,
    pignistic,
    plausibility,
    threshold,
)
from .ds import DSGrid
from .mapfile import SavedMaps, load_maps, save_maps
from .mapper import MAP_NAMES, PLANNING_MAPS, Mapper, check_low_band, footprint_cells, planning_map
from .metrics import map_metrics, score_mapper
from .nav2 import export_nav2, import_nav2
from .raycast import RayHits, cast_rays, ray_cells, ray_evidence, scan_cells, visible_cells
from .recording import Recording, load_recording, replay, save_recording
from .rosbag import is_bag, read_bag, write_bag
from .sonar import BeamEvidence, SonarModel, sonar_evidence, sonar_evidence_dense
from .stereo import StereoConfig, detect_landmarks, landmark_evidence, landmarks_from_frame
from .stereo_calibration import SiftBins, SiftCalibration, SiftModel, default_sift_calibration
from .types import CellEvidence, GridSpec, Landmarks, SonarScan, StereoFrame
from .visibility import camera_visible, lidar_reference, sonar_visible

__all__ = [
    "BAYES_RULES",
    "DS_RULES",
    "MAP_NAMES",
    "PLANNING_MAPS",
    "BayesGrid",
    "BeamEvidence",
    "CellEvidence",
    "DSGrid",
    "FusionConfig",
    "GridSpec",
    "Landmarks",
    "Mapper",
    "RayHits",
    "Recording",
    "SavedMaps",
    "SiftBins",
    "SiftCalibration",
    "SiftModel",
    "SonarBins",
    "SonarCalibration",
    "SonarModel",
    "SonarScan",
    "StereoConfig",
    "StereoFrame",
    "bayes_fuse",
    "belief",
    "camera_visible",
    "cast_rays",
    "check_low_band",
    "default_sift_calibration",
    "default_sonar_calibration",
    "detect_landmarks",
    "discount",
    "discounted_combine",
    "ds_combine",
    "export_nav2",
    "footprint_cells",
    "import_nav2",
    "is_bag",
    "landmark_evidence",
    "landmarks_from_frame",
    "lidar_reference",
    "load_maps",
    "load_recording",
    "logodds_fuse",
    "map_metrics",
    "pignistic",
    "planning_map",
    "plausibility",
    "ray_cells",
    "ray_evidence",
    "read_bag",
    "replay",
    "save_maps",
    "save_recording",
    "scan_cells",
    "score_mapper",
    "sonar_evidence",
    "sonar_evidence_dense",
    "sonar_visible",
    "threshold",
    "visible_cells",
    "write_bag",
]
