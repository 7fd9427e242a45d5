"""The unit's attitude through a multi-position record, for its 3D view.

C_b^n (ENU / RFU) at a display rate, integrated from the ``/imu/data`` gyro increments with
the ``error_model`` record's compensation as the record is read block by block
(:class:`AttitudeIntegrator`, an :class:`~pipeline.view.load.ImuSink`):

    a_k   = (I + B)^-1 (w_k - b) T                 compensated increment [rad], body
    phi_k = a_k + a_(k-1) x a_k / 12               coning (the navigator's and the fit's form)
    C(t_k) = exp(-[w_ie t_k x]) C_0 R_1 ... R_k,   R_k = exp([phi_k x])

where w_k is the sample's mean rate, T the period and t_k the record time of its end: the
Earth turns under the unit (the fit's own model of a rotation, docs/method.md §8; exp(-[w_ie t
x]) commutes out of the product because w_ie^n is constant). The body product is formed
``block`` samples at a time (a product tree over each block, a prefix product over the
blocks, in quaternions, numpy throughout) and kept at each block's last sample, so every sample is
integrated and the attitude is shown at :data:`ATTITUDE_RATE_HZ` (an incomplete last block is
dropped, as for the raw rates' block means). The samples are taken as they are: a gap's lost
samples add no turn.

C_0 follows from the first static position: levelled by its mean compensated specific force
(:func:`pipeline.nav.alignment.level`), its heading the session's reference heading when the
archive has one, else gyrocompassed from the position's mean compensated rate
(:func:`pipeline.nav.alignment.gyrocompass`); that attitude is the one shown at the kept sample
nearest the position's middle. The model's compensation is the record's whole model, the
accelerometers' quadratic term included where the record has it, a coefficient that is not
observable taken as zero (``ErrorModelRecord.compensation``, the one record -> SI conversion,
as the fit's own :meth:`pipeline.nav.multiposition.ErrorModel.compensation`).

Memory: one block of ``/imu/data`` and the kept attitudes (at most
:data:`pipeline.view.decimate.RAW_POINTS_MAX`, as the raw rates' points).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.archive.metadata.error_model import ErrorModelRecord
from pipeline.core.errors import PipelineError
from pipeline.core.units import NS_PER_S
from pipeline.nav.alignment import gyrocompass, level
from pipeline.nav.earth import earth_rate_enu
from pipeline.nav.rotations import (
    dcm_from_quat,
    dcm_from_rotvec,
    quat_from_dcm,
    quat_from_rotvec,
    quat_product,
)
from pipeline.view.decimate import RAW_POINTS_MAX
from pipeline.view.load import ImuPlan
from pipeline.view.timeseries import raw_block

#: Attitudes shown per second: a turn at 20 deg/s (the simulated turntable's) moves 1 deg
#: from one to the next, which the viewer plays smoothly.
ATTITUDE_RATE_HZ = 20.0
#: Rows of the final composition taken at a time (its (rows, 3, 3) temporaries: a few MB).
COMPOSE_ROWS = 8192

@dataclass(frozen=True)
class AttitudeTrack:
    """The shown attitude: record time [ns] (K,) and C_b^n as scalar-first quaternions
    (w, x, y, z) (K, 4); ``block`` samples between two rows."""

    time_ns: np.ndarray
    quat_wxyz: np.ndarray
    block: int

    def __len__(self) -> int:
        return len(self.time_ns)


def _block_products(q: np.ndarray) -> np.ndarray:
    """(G, D, 4) -> (G, 4): q[:, 0] q[:, 1] ... q[:, D - 1], a pairwise tree."""
    while q.shape[1] > 1:
        if q.shape[1] % 2:
            unit = np.zeros((len(q), 1, 4))
            unit[..., 0] = 1.0
            q = np.concatenate([q, unit], axis=1)
        q = quat_product(q[:, 0::2], q[:, 1::2])
    return q[:, 0]


def _prefix_products(q: np.ndarray) -> np.ndarray:
    """(G, 4) -> (G, 4) with row k = q[0] ... q[k] (doubling: log2 G products)."""
    out = np.array(q, dtype=float)
    shift = 1
    while shift < len(out):
        out[shift:] = quat_product(out[:-shift], out[shift:])
        shift *= 2
    return out


class AttitudeIntegrator:
    """The attitude of the module docstring, fed ``/imu/data`` block by block.

    Args:
        model: the archive's ``error_model`` record (the compensation and the first static
            position, record seconds).
        latitude_deg: the site's latitude (the Earth rate); None: the Earth rate left out.
        heading_ref_deg: the first position's heading, clockwise from north; None:
            gyrocompassed.
    """

    def __init__(self, model: ErrorModelRecord, latitude_deg: float | None,
                 heading_ref_deg: float | None) -> None:
        self.compensation = model.compensation()
        self.lat_rad = None if latitude_deg is None else math.radians(latitude_deg)
        self.heading_ref_deg = heading_ref_deg
        self.w_ie = np.zeros(3) if self.lat_rad is None else earth_rate_enu(self.lat_rad)
        first = model.static_s[0] if model.static_s else (0.0, 0.0)
        self._first_ns = (round(first[0] * NS_PER_S), round(first[1] * NS_PER_S))
        self._first_sums = np.zeros(6)
        self._first_count = 0
        self.plan: ImuPlan | None = None
        self.block = 1
        self._pending_q = np.zeros((0, 4))
        self._pending_t = np.zeros(0, dtype=np.int64)
        self._a_prev = np.zeros(3)
        self._carry = np.array([1.0, 0.0, 0.0, 0.0])
        self._times: list[np.ndarray] = []
        self._products: list[np.ndarray] = []

    def start(self, plan: ImuPlan) -> None:
        """The record's plan: its start and period, and the block of :data:`ATTITUDE_RATE_HZ`
        (longer where the record would give more than RAW_POINTS_MAX rows)."""
        self.plan = plan
        self.block = raw_block(plan.period_s, ATTITUDE_RATE_HZ, plan.n_samples, RAW_POINTS_MAX)

    def add(self, cols: dict[str, np.ndarray]) -> None:
        """The next block of ``/imu/data`` (columns of ``iter_imu``)."""
        if self.plan is None:
            raise RuntimeError("AttitudeIntegrator.add before start")
        t = np.asarray(cols["log_time_ns"], dtype=np.int64) - np.int64(self.plan.t0_ns)
        if len(t) == 0:
            return
        rate = np.asarray(cols["angular_velocity_radps"], dtype=float)
        self._add_first_position(t, rate, cols["linear_acceleration_mps2"])
        a = self.compensation.rates(rate) * self.plan.period_s
        before = np.vstack([self._a_prev[None], a[:-1]])
        self._a_prev = a[-1].copy()
        q = quat_from_rotvec(a + np.cross(before, a) / 12.0)
        q = np.concatenate([self._pending_q, q])
        t = np.concatenate([self._pending_t, t])
        whole = len(q) // self.block * self.block
        self._pending_q, self._pending_t = q[whole:], t[whole:]
        if whole == 0:
            return
        groups = _block_products(q[:whole].reshape(-1, self.block, 4))
        body = quat_product(self._carry, _prefix_products(groups))
        body /= np.linalg.norm(body, axis=1, keepdims=True)
        self._carry = body[-1]
        self._times.append(t[self.block - 1:whole:self.block])
        self._products.append(body)

    def _add_first_position(self, t_ns: np.ndarray, rate: np.ndarray,
                            force: np.ndarray) -> None:
        """Sum the rates and forces of the samples whose middle lies in the first position."""
        assert self.plan is not None
        middle = t_ns - np.int64(round(0.5 * self.plan.period_s * NS_PER_S))
        inside = (middle >= self._first_ns[0]) & (middle < self._first_ns[1])
        if inside.any():
            self._first_sums[:3] += rate[inside].sum(axis=0)
            self._first_sums[3:] += np.asarray(force, float)[inside].sum(axis=0)
            self._first_count += int(inside.sum())

    def first_attitude(self) -> np.ndarray:
        """C_b^n (3, 3) of the first position (module docstring); identity without samples."""
        if self._first_count == 0:
            return np.eye(3)
        mean = self._first_sums / self._first_count
        rate = self.compensation.rates(mean[None, :3])
        force = self.compensation.forces(mean[None, 3:])
        if self.heading_ref_deg is None and self.lat_rad is not None:
            try:
                return gyrocompass(rate, force, lat_rad=self.lat_rad, warn=False)
            except PipelineError:  # near a pole, or no horizontal rate: heading 0
                pass
        return level(force, heading_ref_rad=math.radians(self.heading_ref_deg or 0.0))

    def result(self) -> AttitudeTrack:
        """The attitude at every kept sample."""
        if not self._times:
            return AttitudeTrack(np.zeros(0, dtype=np.int64), np.zeros((0, 4)), self.block)
        time_ns = np.concatenate(self._times)
        body = np.concatenate(self._products)  # (K, 4): R_1 ... R_k at each kept sample
        time_s = time_ns / NS_PER_S
        # C(t) = E(t) C_0 P(t) equal to the levelled attitude at the row nearest the middle
        mid_ns = 0.5 * (self._first_ns[0] + self._first_ns[1])
        k = int(np.argmin(np.abs(time_ns - mid_ns)))
        earth_k = dcm_from_rotvec(-self.w_ie * time_s[k])
        c_0 = earth_k.T @ self.first_attitude() @ dcm_from_quat(body[k]).T
        quat = np.empty((len(time_ns), 4))
        for a in range(0, len(time_ns), COMPOSE_ROWS):
            b = a + COMPOSE_ROWS
            earth = dcm_from_rotvec(-self.w_ie[None] * time_s[a:b, None])
            quat[a:b] = quat_from_dcm(earth @ c_0 @ dcm_from_quat(body[a:b]))
        return AttitudeTrack(time_ns, quat, self.block)
