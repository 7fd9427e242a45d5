"""Unit conversions: every conversion constant of the project, written once.

Naming scheme: ``X_PER_Y`` is how many X one Y holds, so a value in Y times ``X_PER_Y`` is
in X, and a value in X divided by it is in Y: ``bias_dph = bias_radps * DPH_PER_RADPS``,
``bias_radps = bias_dph / DPH_PER_RADPS``. The unit abbreviations are the name suffixes of
the package docstring (:mod:`pipeline`): ``RAD``, ``DEG``, ``ARCSEC``, ``RADPS`` (rad/s),
``DPH`` (deg/h), ``DPSH`` (deg/sqrt(h)), ``RADPSS`` (rad/sqrt(s)), ``MPSH`` (m/s/sqrt(h)),
``MPSS`` (m/s/sqrt(s)), ``MPS2`` (m/s^2), ``UG`` (micro-g), ``G`` (standard gravity), ``S``,
``H``, ``US``, ``NS``; ``SQRTS_PER_SQRTH`` is 60 (sqrt(1 h) = 60 sqrt(1 s)).

Each constant keeps the exact expression the modules used before it moved here, so that
converted numbers stay bit for bit what they were. Pure Python: this module imports nothing
of MCAP, Rerun or the CLI (the science core :mod:`pipeline.nav` imports it).
"""

from __future__ import annotations

import math

# --- time ----------------------------------------------------------------------------------------

S_PER_H = 3600.0
S_PER_DAY = 86_400
SQRTS_PER_SQRTH = 60.0
NS_PER_S = 1_000_000_000
NS_PER_US = 1000
S_PER_NS = 1e-9
S_PER_US = 1e-6

# --- angles and angular rates --------------------------------------------------------------------

DEG_PER_RAD = 180.0 / math.pi
RAD_PER_DEG = math.pi / 180.0
ARCSEC_PER_RAD = 180.0 * 3600.0 / math.pi
RAD_PER_ARCSEC = math.pi / (180.0 * 3600.0)
DPH_PER_RADPS = DEG_PER_RAD * S_PER_H
ARCMIN_PER_DEG = 60.0

# --- noise densities -----------------------------------------------------------------------------

#: deg/sqrt(h) -> rad/sqrt(s): deg -> rad, and sqrt(h) = 60 sqrt(s).
RADPSS_PER_DPSH = RAD_PER_DEG / SQRTS_PER_SQRTH
#: m/s/sqrt(h) -> m/s/sqrt(s).
MPSS_PER_MPSH = 1.0 / SQRTS_PER_SQRTH

# --- specific force ------------------------------------------------------------------------------

#: Standard gravity g0 [m/s^2]: the micro-g of accelerometer biases is 1e-6 g0.
STANDARD_GRAVITY_MPS2 = 9.80665
#: micro-g in m/s^2 (standard gravity convention for accelerometer biases).
MPS2_PER_UG = 9.80665e-6
UG_PER_MPS2 = 1e6 / STANDARD_GRAVITY_MPS2
#: micro-g in g (of whatever gravity the source scales with, e.g. PSINS' local g).
G_PER_UG = 1e-6

# --- dimensionless -------------------------------------------------------------------------------

#: A part per million as a ratio (scale factors).
RATIO_PER_PPM = 1e-6
