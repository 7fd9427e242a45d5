"""Where the unit stood and where it pointed: the site of one calibration.

Conventions: package docstring (:mod:`pipeline`). The session holds these facts optional
(:class:`pipeline.core.session.Session`); a :class:`Site` holds them known, in degrees and
metres as the operator gives them, and converts to radians at one place for the science
(:class:`Position`, what the navigator and the estimators take).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Position:
    """Geodetic position of a navigator's start in SI: latitude and longitude [rad], height
    above the ellipsoid [m]."""

    lat_rad: float
    lon_rad: float = 0.0
    height_m: float = 0.0


@dataclass(frozen=True)
class Site:
    """Geodetic position and reference heading of a stationary unit.

    latitude_deg, longitude_deg: position [deg]; height_m: height above the ellipsoid [m];
    heading_ref_deg: the heading of the body Y axis clockwise from true north [deg] (None:
    unknown, the calibration gyrocompasses and warns that the east bias is unobservable);
    heading_ref_sigma_deg: its 1 sigma [deg] (0 when not given).
    """

    latitude_deg: float
    longitude_deg: float = 0.0
    height_m: float = 0.0
    heading_ref_deg: float | None = None
    heading_ref_sigma_deg: float = 0.0

    @property
    def lat_rad(self) -> float:
        """Latitude [rad]."""
        return math.radians(self.latitude_deg)

    @property
    def lon_rad(self) -> float:
        """Longitude [rad]."""
        return math.radians(self.longitude_deg)

    @property
    def position(self) -> Position:
        """The site's position in radians and metres."""
        return Position(self.lat_rad, self.lon_rad, self.height_m)

    @property
    def heading_ref_rad(self) -> float | None:
        """Reference heading [rad], None when unknown."""
        return None if self.heading_ref_deg is None else math.radians(self.heading_ref_deg)

    @property
    def heading_ref_sigma_rad(self) -> float:
        """1 sigma of the reference heading [rad]."""
        return math.radians(self.heading_ref_sigma_deg)
