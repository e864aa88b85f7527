"""Settings of the simulated robot and its sensors."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["WorldConfig"]


@dataclass(frozen=True)
class WorldConfig:
    """Robot, sonar, camera and physics settings of a :class:`sim.World`, checked when built.

    Parameters
    ----------
    sonar_aperture_deg : float
        Full cone angle Ψ of every sonar, degrees, in (0, 180).
    sonar_min_range, sonar_max_range : float
        Blind zone μ and maximum range R_max, metres, ``0 <= μ < R_max``.
    sonar_rays : int
        Rays in each cone's horizontal fan, spread evenly from −Ψ/2 to +Ψ/2 (1: the axis only).
        The default 13 spaces them ≈2° apart at Ψ = 25°: with 7 (≈4°) a door
        frame seen end-on at 1.5 m slipped between rays, so the first echo
        came from behind it and the inverse model cleared cells inside it.
        ``mj_multiRay``'s cost is mostly per call, not per ray.
    sonar_elevations_deg : tuple of float
        Elevation angles of the fan, degrees; each within ±Ψ/2. The default, one
        horizontal fan, keeps the floor out of the cones.
    sonar_height : float
        Height of the transducers above the floor, metres (the Pioneer's ring is at about 0.2 m).
    truth_band : float
        Half-height of the band around ``sonar_height`` whose geoms make up the
        ground truth, metres.
    range_sigma_rel : float
        Gaussian range noise σ as a fraction of the range (0: off).
    dropout_prob : float
        Probability that a reading is lost whatever the geometry (reported as no echo).
    specular_prob : float
        Probability that an echo off a surface hit at more than
        ``specular_incidence_deg`` from its normal is reflected away (no echo).
    specular_incidence_deg : float
        Incidence angle beyond which specular misses can happen, degrees, in [0, 90).
    camera_width, camera_height : int
        Image size, pixels.
    camera_fovy_deg : float
        Vertical field of view of both cameras, degrees, in (0, 180).
    stereo_baseline : float
        Distance between the two optical centres, metres (> 0).
    camera_mount_height : float
        Height of the optical centres above the floor, metres (> 0).
    max_linear_speed : float
        Limit on the commanded forward speed ``|v|``, m/s (> 0).
    max_angular_speed : float
        Limit on the commanded turn rate ``|ω|``, rad/s (> 0).
    timestep : float
        Physics timestep, seconds, in (0, 0.01]. The default 10 ms keeps the
        forward/turn accuracy tests within 2 % (implicitfast integrator) and
        halves the physics cost against 5 ms, which is what lets the world run
        at a real-time factor above 200 with the sonar at 10 Hz
        (``benchmarks/bench_world.py``).
    """

    sonar_aperture_deg: float = 25.0
    sonar_min_range: float = 0.1
    sonar_max_range: float = 5.0
    sonar_rays: int = 13
    sonar_elevations_deg: tuple[float, ...] = (0.0,)
    sonar_height: float = 0.2
    truth_band: float = 0.1
    range_sigma_rel: float = 0.0
    dropout_prob: float = 0.0
    specular_prob: float = 0.0
    specular_incidence_deg: float = 30.0
    camera_width: int = 320
    camera_height: int = 240
    camera_fovy_deg: float = 60.0
    stereo_baseline: float = 0.12
    camera_mount_height: float = 0.4
    max_linear_speed: float = 0.75
    max_angular_speed: float = 1.5
    timestep: float = 0.01

    def __post_init__(self) -> None:
        def finite(name: str) -> float:
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"WorldConfig.{name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"WorldConfig.{name} must be finite, got {value!r}")
            return value

        def positive(name: str) -> None:
            if not finite(name) > 0:
                raise ValueError(f"WorldConfig.{name} must be > 0, got {getattr(self, name)!r}")

        def probability(name: str) -> None:
            if not 0.0 <= finite(name) <= 1.0:
                raise ValueError(
                    f"WorldConfig.{name} must be a probability in [0, 1], "
                    f"got {getattr(self, name)!r}"
                )

        def integer(name: str, lo: int, hi: int) -> None:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise ValueError(
                    f"WorldConfig.{name} must be an integer in [{lo}, {hi}], got {value!r}"
                )

        if not 0.0 < finite("sonar_aperture_deg") < 180.0:
            raise ValueError(
                "WorldConfig.sonar_aperture_deg must be in (0, 180), "
                f"got {self.sonar_aperture_deg!r}"
            )
        if finite("sonar_min_range") < 0:
            raise ValueError(
                f"WorldConfig.sonar_min_range must be >= 0, got {self.sonar_min_range!r}"
            )
        positive("sonar_max_range")
        if not self.sonar_min_range < self.sonar_max_range:
            raise ValueError(
                "WorldConfig.sonar_min_range must be < sonar_max_range, got "
                f"{self.sonar_min_range!r} >= {self.sonar_max_range!r}"
            )
        integer("sonar_rays", 1, 512)
        try:
            elevations = tuple(float(e) for e in self.sonar_elevations_deg)
        except (TypeError, ValueError):
            raise ValueError(
                "WorldConfig.sonar_elevations_deg must be a sequence of numbers, got "
                f"{self.sonar_elevations_deg!r}"
            ) from None
        half = self.sonar_aperture_deg / 2
        if not elevations or not all(
            math.isfinite(e) and abs(e) <= half + 1e-9 for e in elevations
        ):
            raise ValueError(
                "WorldConfig.sonar_elevations_deg must be a non-empty sequence within "
                f"±aperture/2 = ±{half}°, got {self.sonar_elevations_deg!r}"
            )
        object.__setattr__(self, "sonar_elevations_deg", elevations)
        positive("sonar_height")
        positive("truth_band")
        if finite("range_sigma_rel") < 0:
            raise ValueError(
                f"WorldConfig.range_sigma_rel must be >= 0, got {self.range_sigma_rel!r}"
            )
        probability("dropout_prob")
        probability("specular_prob")
        if not 0.0 <= finite("specular_incidence_deg") < 90.0:
            raise ValueError(
                "WorldConfig.specular_incidence_deg must be in [0, 90), got "
                f"{self.specular_incidence_deg!r}"
            )
        integer("camera_width", 8, 8192)
        integer("camera_height", 8, 8192)
        if not 0.0 < finite("camera_fovy_deg") < 180.0:
            raise ValueError(
                f"WorldConfig.camera_fovy_deg must be in (0, 180), got {self.camera_fovy_deg!r}"
            )
        positive("stereo_baseline")
        positive("camera_mount_height")
        positive("max_linear_speed")
        positive("max_angular_speed")
        positive("timestep")
        if self.timestep > 0.01:
            raise ValueError(
                "WorldConfig.timestep must be <= 0.01 s for stable wheel contacts, "
                f"got {self.timestep!r}"
            )

    @property
    def sonar_aperture(self) -> float:
        """Full cone angle Ψ, radians."""
        return math.radians(self.sonar_aperture_deg)
