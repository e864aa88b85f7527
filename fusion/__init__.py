"""Occupancy mapping from sonar and SIFT stereo: Bayes and Dempster-Shafer grids and their fusion.

Pure numpy (OpenCV for the SIFT front end only): nothing here imports
``mujoco`` or ``sim``, so a real robot's logs feed it as well as the simulator.
Equation numbers refer to the paper; ``shared/MODEL.md`` (mirrored in
``docs/fusion.md``) gives the corrected forms implemented here.
"""

from .types import CellEvidence, GridSpec, Landmarks, SonarScan, StereoFrame

__all__ = ["CellEvidence", "GridSpec", "Landmarks", "SonarScan", "StereoFrame"]
# Each module below adds its public names (one import line and an __all__ extension each).
