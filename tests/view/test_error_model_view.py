"""The Rerun view `run` writes for a multi-position record: sequence, residuals, raw rates and
the unit's attitude in 3D.

Real files: a simulated 300 s turntable sequence through `run`; the recording is read back
with Rerun's own reader and compared with the processed archive's ``error_model`` record, with
the simulated turntable rate and with the simulator's truth file (the positions' attitudes).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pyarrow as pa
import pytest
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from pipeline.archive.metadata.error_model import ErrorModelRecord, coefficient_keys
from pipeline.archive.reader import ArchiveReader
from pipeline.core.units import (
    DPH_PER_RADPS,
    G_PER_UG,
    MPSS_PER_MPSH,
    NS_PER_S,
    RADPSS_PER_DPSH,
    RATIO_PER_PPM,
    STANDARD_GRAVITY_MPS2,
)
from pipeline.core.vocabulary import (
    ERROR_MODEL_RECORD,
    GYRO_RATE_ENTITY,
    UNIT_ENTITY,
    truth_path_for,
)
from pipeline.nav.rotations import dcm_from_quat, dcm_from_rotvec
from pipeline.run import RunOptions, run
from pipeline.sim.config import PRESETS
from pipeline.sim.stage import simulate_to_file
from pipeline.view.attitude_track import AttitudeIntegrator
from pipeline.view.error_model import (
    BODY_ENTITY,
    FORCE_RESIDUAL_ENTITY,
    RATE_RESIDUAL_ENTITY,
    ROTATION_ENTITY,
    STATIC_ENTITY,
)
from pipeline.view.load import ImuPlan, imu_plan


def _series(rrd) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """entity -> (record time [ns], (N, k) scalars) of every temporal scalar entity."""
    times: dict[str, list[int]] = {}
    values: dict[str, list] = {}
    for chunk in RrdReader(rrd).stream():
        rb = chunk.to_record_batch()
        if chunk.is_static or "Scalars:scalars" not in rb.schema.names:
            continue
        path = str(chunk.entity_path)
        times.setdefault(path, []).extend(rb.column("time").cast(pa.int64()).to_pylist())
        values.setdefault(path, []).extend(rb.column("Scalars:scalars").to_pylist())
    out = {}
    for path, t in times.items():
        order = np.argsort(np.asarray(t), kind="stable")
        out[path] = (np.asarray(t, np.int64)[order], np.asarray(values[path], float)[order])
    return out


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """The configuration, the run's outputs, the processed archive's ``error_model`` record and
    the truth file of a simulated 300 s sequence run with `run`'s defaults."""
    tmp = tmp_path_factory.mktemp("mpview")
    cfg = dataclasses.replace(PRESETS["default"], procedure="multiposition", duration_s=300.0,
                              seed=5, gyro_scale_ppm=(400.0, -300.0, 200.0))
    dump = tmp / "mp.bin"
    simulate_to_file(cfg, dump)
    result = run(dump, tmp / "out", RunOptions())
    record = ErrorModelRecord.from_record(
        ArchiveReader(result.paths.processed).metadata()[ERROR_MODEL_RECORD])
    truth = json.loads(truth_path_for(dump).read_text())
    return cfg, result.paths, record, truth


@pytest.fixture(scope="module")
def viewed(ran):
    cfg, paths, record, _truth = ran
    return cfg, record, _series(paths.rrd)


def test_the_sequence_is_the_records(viewed):
    """The static series steps to 1 at each static interval's start and back to 0 at its end
    (the record's times, to the nanosecond), and each rotation's point is its net angle."""
    _cfg, record, series = viewed
    t, v = series[STATIC_ENTITY]
    edges = np.array([[a, b] for a, b in record.static_s]).ravel()
    assert np.array_equal(np.unique(t), np.unique(np.round(edges * NS_PER_S).astype(np.int64)))
    mids = [(a + b) / 2.0 for a, b in record.static_s]
    gaps = [(a + b) / 2.0 for a, b in record.rotations_s]
    # the step series' last value at or before a time: 1 inside an interval, 0 in a rotation
    def level(time_s: float) -> float:
        return float(v[np.searchsorted(t, time_s * NS_PER_S, side="right") - 1, 0])
    assert all(level(s) == 1.0 for s in mids)
    assert all(level(s) == 0.0 for s in gaps)
    t_rot, angle = series[ROTATION_ENTITY]
    assert len(t_rot) == len(record.rotations_s) == 17
    assert angle[:, 0] == pytest.approx(record.rotation_deg, abs=0.0)


def test_each_positions_residual_before_and_after_is_the_records(viewed):
    """Four series of 18 points (force and rate, before and after), at each position's middle,
    holding the record's numbers exactly."""
    _cfg, record, series = viewed
    mids = np.round(np.array([(a + b) / 2.0 for a, b in record.static_s]) * NS_PER_S)
    for stage, rows in (("before", record.residual_before), ("after", record.residual_after)):
        expected = np.array(rows)
        t, force = series[f"{FORCE_RESIDUAL_ENTITY}/{stage}"]
        _, rate = series[f"{RATE_RESIDUAL_ENTITY}/{stage}"]
        assert np.array_equal(t, mids.astype(np.int64))
        assert np.array_equal(force, expected[:, :3])
        assert np.array_equal(rate, expected[:, 3:])


def test_the_raw_gyro_rates_show_the_turntable_turning(viewed):
    """During the first rotation (about X) the shown gyro X rate reaches the turntable's
    commanded rate; the points are block means of 0.1 s, so the plateau's are the rate
    itself (within the 400 ppm scale error and the 1 deg/h bias, < 0.1 %)."""
    cfg, record, series = viewed
    t, rate_dph = series[GYRO_RATE_ENTITY]
    a, b = record.rotations_s[0]
    inside = (t > a * NS_PER_S) & (t < b * NS_PER_S)
    peak = np.abs(rate_dph[inside, 0]).max()
    assert peak == pytest.approx(cfg.turn_rate_dps * 3600.0, rel=1e-3)
    assert np.abs(rate_dph[inside, 1:]).max() < 1e-2 * peak


def _temporal(rrd, entity: str, column: str) -> tuple[np.ndarray, list]:
    """(record time [ns], values) of one component of ``entity``'s temporal rows, by time."""
    times: list[int] = []
    values: list = []
    for chunk in RrdReader(rrd).stream():
        rb = chunk.to_record_batch()
        if chunk.is_static or str(chunk.entity_path) != entity or column not in rb.schema.names:
            continue
        times.extend(rb.column("time").cast(pa.int64()).to_pylist())
        values.extend(rb.column(column).to_pylist())
    order = np.argsort(np.asarray(times), kind="stable")
    return np.asarray(times, np.int64)[order], [values[i] for i in order]


def _attitudes(rrd) -> tuple[np.ndarray, np.ndarray]:
    """(record time [ns] (K,), C_b^n (K, 3, 3)) of the 3D view's case."""
    t, q = _temporal(rrd, BODY_ENTITY, "Transform3D:quaternion")
    xyzw = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    return t, dcm_from_quat(xyzw[:, [3, 0, 1, 2]])


def _true_positions(truth: dict) -> list[tuple[float, float, np.ndarray]]:
    """(start_s, end_s, C_b^n) of every static position of the truth file: its first attitude
    turned about each rotation's case axis by its angle (pipeline.nav.turntable's sequence)."""
    c = np.asarray(truth["C_b_n"], float)
    out = []
    for seg in truth["sequence"]:
        if seg["kind"] == "static":
            out.append((seg["start_s"], seg["end_s"], c))
        else:
            axis = np.eye(3)["XYZ".index(seg["axis"])]
            c = c @ dcm_from_rotvec(axis * np.radians(seg["angle_deg"]))
    return out


def _up_errors_rad(time_ns: np.ndarray, c_shown: np.ndarray, record: ErrorModelRecord,
                   truth: dict) -> tuple[np.ndarray, np.ndarray]:
    """At each static position's middle (the record's intervals, each matched to the truth's
    position it lies in): the angle [rad] between the shown up axis in body, C^T (0, 0, 1), and
    the true one (the true mean specific force's direction), and the middle [s]."""
    positions = _true_positions(truth)
    errors, mids = [], []
    for a, b in record.static_s:
        mid = 0.5 * (a + b)
        [c_true] = [c for s0, s1, c in positions if s0 <= mid < s1]
        row = int(np.argmin(np.abs(time_ns - mid * NS_PER_S)))
        cos = float(np.clip(c_shown[row][2] @ c_true[2], -1.0, 1.0))
        errors.append(np.arccos(cos))
        mids.append(mid)
    return np.array(errors), np.array(mids)


def _up_bound_rad(cfg, record: ErrorModelRecord, mids_s: np.ndarray) -> np.ndarray:
    """The 4 sigma bound of each position's up-axis error [rad], from what the attitude is made
    of (pipeline.view.attitude_track), each term a 1 sigma tilt per axis:

    - levelling at position 1: the fitted accelerometer bias (sigma_a / g) and the white noise
      of that position's mean force (VRW / sqrt(dwell) / g);
    - the gauge: the case axes the truth is in against the accelerometer triad the
      compensated body is (A has no cross-coupling in this configuration, so only the fit's
      lower-triangle sigma);
    - the gyros since position 1: angle random walk ARW sqrt(t), the fitted bias's sigma_b t,
      and the fitted matrix's sigma_B times the angle turned so far (every turn's error taken
      as adding up, the worst case);
    - the file's float32 quaternions: 1e-7 rad.
    """
    sig = {key: record.value(key)[1] for key in
           ("gyro_bias_x_dph", "gyro_bias_y_dph", "gyro_bias_z_dph", "accel_bias_x_ug",
            "accel_bias_y_ug")}
    matrix = [record.value(f"gyro_matrix_{i}{j}_ppm")[1] for i in "xyz" for j in "xyz"]
    cross_a = [record.value(k)[1] for k in ("accel_matrix_yx_ppm", "accel_matrix_zx_ppm",
                                            "accel_matrix_zy_ppm")]
    g = STANDARD_GRAVITY_MPS2
    (a1, b1), *_ = record.static_s
    t = mids_s - 0.5 * (a1 + b1)
    vrw = cfg.vrw_mpsh * MPSS_PER_MPSH  # m/s/sqrt(s)
    arw = cfg.arw_dpsh * RADPSS_PER_DPSH  # rad/sqrt(s)
    sigma_a = max(sig["accel_bias_x_ug"], sig["accel_bias_y_ug"]) * G_PER_UG
    sigma_b = max(sig[f"gyro_bias_{i}_dph"] for i in "xyz") / DPH_PER_RADPS
    turned = np.array([np.radians(sum(record.rotation_deg[:k])) for k in
                       range(len(mids_s))])
    terms = (sigma_a ** 2 + (vrw / np.sqrt(b1 - a1) / g) ** 2
             + (max(cross_a) * RATIO_PER_PPM) ** 2
             + arw ** 2 * t + (sigma_b * t) ** 2 + (max(matrix) * RATIO_PER_PPM * turned) ** 2)
    return 4.0 * np.sqrt(terms) + 1e-7


def test_the_unit_turns_through_the_whole_sequence_at_20_hz(ran):
    """One attitude per 5 samples (20 Hz at 100 Hz), each at its block's last sample, through
    the whole record: the turns at 10 deg/s move the case 0.5 deg from one to the next."""
    _cfg, paths, _record, truth = ran
    t, c = _attitudes(paths.rrd)
    n = ArchiveReader(paths.processed).topics()["/imu/data"].message_count
    assert n == truth["n_samples"]
    assert len(t) == n // 5
    assert np.array_equal(t, np.arange(1, n // 5 + 1, dtype=np.int64) * 50_000_000)
    step = np.degrees(np.arccos(np.clip((np.einsum("kij,kij->k", c[1:], c[:-1]) - 1) / 2,
                                        -1, 1)))
    assert step.max() == pytest.approx(10.0 * 0.05, rel=1e-2)


def test_the_shown_up_axis_is_the_true_one_at_every_position(ran):
    """At every position's middle the shown attitude's up axis (C^T (0, 0, 1) in body) is the
    true specific force's direction within the bound of :func:`_up_bound_rad`; the same
    integration with the raw gyros (no compensation) misses it by more than that bound at
    most positions (400 ppm of scale error on X turn the case 0.6 mrad per quarter turn),
    so the compensation is what makes the view agree."""
    cfg, paths, record, truth = ran
    t, c = _attitudes(paths.rrd)
    errors, mids = _up_errors_rad(t, c, record, truth)
    bound = _up_bound_rad(cfg, record, mids)
    assert len(errors) == len(record.static_s) == 18
    assert np.all(errors <= bound), np.c_[errors, bound]
    raw = AttitudeIntegrator(dataclasses.replace(record, values=(0.0,) * len(record.values)),
                             cfg.latitude_deg, cfg.heading_deg)
    plan = imu_plan(paths.processed, raw_rate_hz=10.0)
    assert plan is not None
    raw.start(plan)
    for cols in ArchiveReader(paths.processed).iter_imu(1 << 16):
        raw.add(cols)
    track = raw.result()
    raw_errors, _ = _up_errors_rad(track.time_ns, dcm_from_quat(track.quat_wxyz), record, truth)
    assert np.mean(raw_errors > bound) > 0.5, np.c_[raw_errors, bound]


def test_each_position_is_named_on_the_case(ran):
    """The case's label at each position's middle is that position's number, at each
    rotation's middle the rotation's."""
    _cfg, paths, record, _truth = ran
    t, labels = _temporal(paths.rrd, f"{BODY_ENTITY}/case", "Boxes3D:labels")
    def label_at(time_s: float) -> str:
        return labels[int(np.searchsorted(t, time_s * NS_PER_S, side="right")) - 1][0]
    for k, (a, b) in enumerate(record.static_s, start=1):
        assert label_at(0.5 * (a + b)) == f"position {k} of 18"
    for k, (a, b) in enumerate(record.rotations_s, start=1):
        assert label_at(0.5 * (a + b)) == (
            f"rotation {k}: {record.rotation_deg[k - 1]:.0f} deg about "
            f"{record.rotation_axis[k - 1]}")


def test_the_blueprint_shows_the_unit_in_3d_beside_the_sequence(ran):
    """The blueprint's top row holds the gyro rates, the sequence plot and a 3D view of the
    ENU scene /unit, in this order."""
    _cfg, paths, _record, _truth = ran
    reader = RrdReader(paths.rrd)
    [store] = reader.blueprints()
    parts: dict[str, dict] = {}
    for chunk in reader.stream(store=store):
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            parts.setdefault(str(chunk.entity_path), {})[name] = rb.column(name).to_pylist()[-1]
    views = {path.strip("/"): p for path, p in parts.items()
             if "ViewBlueprint:class_identifier" in p}
    spatial = [path for path, p in views.items()
               if p["ViewBlueprint:class_identifier"] == ["3D"]]
    assert len(spatial) == 1
    assert views[spatial[0]]["ViewBlueprint:space_origin"] == [UNIT_ENTITY]
    [top] = [p["ContainerBlueprint:contents"] for p in parts.values()
             if spatial[0] in (p.get("ContainerBlueprint:contents") or [])]
    assert rrb.components.ContainerKind(
        next(p for p in parts.values() if p.get("ContainerBlueprint:contents") == top)
        ["ContainerBlueprint:container_kind"][0]) == rrb.components.ContainerKind.Horizontal
    names = [views[c]["ViewBlueprint:display_name"][0] for c in top]
    assert names[:2] == ["gyro rates [deg/h]", "sequence: static intervals, rotations"]
    assert names[2].startswith("unit attitude") and len(names) == 3


def _turning_blocks(n: int, cut: int, rate_radps: float) -> list[dict[str, np.ndarray]]:
    """``n`` samples at 100 Hz, still for the first second, then turning at ``rate_radps``
    about body Z, gravity along Z, as ``iter_imu`` blocks of ``cut`` samples."""
    k = np.arange(n)
    rate = np.zeros((n, 3))
    rate[k >= 100, 2] = rate_radps
    force = np.tile([0.0, 0.0, 9.81], (n, 1))
    time_ns = (k + 1) * 10_000_000
    return [{"log_time_ns": time_ns[a:a + cut], "angular_velocity_radps": rate[a:a + cut],
             "linear_acceleration_mps2": force[a:a + cut]} for a in range(0, n, cut)]


def test_a_constant_turn_integrates_exactly_whatever_the_blocks():
    """Without Earth rate and compensation, a unit still for 1 s (its first position) and then
    turning at 0.2 rad/s about its vertical axis stands at exp([(0, 0, 0.2 (t - 1)) x]) at
    every shown row (one axis: no coning; float products: 1e-12 rad), whatever the blocks the
    samples come in (an odd cut carries part of a 5-sample group from block to block)."""
    n, zeros = 1003, (0.0,) * len(coefficient_keys())
    record = ErrorModelRecord(zeros, zeros, (True,) * len(zeros), "gauge", ((0.0, 1.0),),
                              (), (), (), 1.0, 1)
    tracks = []
    for cut in (n, 7, 64):
        integ = AttitudeIntegrator(record, None, 0.0)
        integ.start(ImuPlan(0, 0.01, 10, n))
        for cols in _turning_blocks(n, cut, 0.2):
            integ.add(cols)
        tracks.append(integ.result())
    whole = tracks[0]
    assert whole.block == 5 and len(whole) == n // 5
    t_s = whole.time_ns / NS_PER_S
    rv = np.zeros((len(t_s), 3))
    rv[:, 2] = 0.2 * np.maximum(t_s - 1.0, 0.0)
    expected = dcm_from_rotvec(rv)
    np.testing.assert_allclose(dcm_from_quat(whole.quat_wxyz), expected, rtol=0, atol=1e-12)
    for other in tracks[1:]:
        assert np.array_equal(other.time_ns, whole.time_ns)
        np.testing.assert_allclose(other.quat_wxyz, whole.quat_wxyz, rtol=0, atol=1e-13)


def test_the_first_position_is_levelled_with_the_quadratic_term_removed():
    """A unit standing tilted (roll 30 deg, pitch 20 deg) whose accelerometers carry a quadratic
    term k (300, -200, 500 micro-g/g^2): with the record's k the levelled up axis is the true
    one to the compensation's 2 k^2 f^3 (at most 2 (500e-6)^2 = 5e-7 of g, so 5e-7 rad); a
    record without the term (written before its keys) tilts it by the angle between f and
    f + k f^2, 2.5e-4 rad here."""
    from pipeline.core.units import UGPG2_PER_S2PM
    from pipeline.nav.rotations import dcm_from_euler

    c_true = dcm_from_euler(0.0, np.radians(20.0), np.radians(30.0))
    f_true = c_true.T @ np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])
    k_ugpg2 = (300.0, -200.0, 500.0)
    f_meas = f_true + np.asarray(k_ugpg2) / UGPG2_PER_S2PM * f_true**2
    n, zeros = 100, (0.0,) * len(coefficient_keys())
    cols = {"log_time_ns": (np.arange(n) + 1) * 10_000_000,
            "angular_velocity_radps": np.zeros((n, 3)),
            "linear_acceleration_mps2": np.tile(f_meas, (n, 1))}
    older = ErrorModelRecord(zeros, zeros, (True,) * len(zeros), "gauge", ((0.0, 1.0),),
                             (), (), (), 1.0, 1)
    with_k = dataclasses.replace(older, nuisance_values=k_ugpg2, nuisance_sigmas=(1.0,) * 3,
                                 nuisance_observable=(True,) * 3)

    def up_error_rad(record: ErrorModelRecord) -> float:
        integ = AttitudeIntegrator(record, None, 0.0)
        integ.start(ImuPlan(0, 0.01, 10, n))
        integ.add(cols)
        up = integ.first_attitude()[2]  # C^T Up: the body's up axis
        return float(np.arccos(np.clip(up @ f_true / np.linalg.norm(f_true), -1.0, 1.0)))

    assert up_error_rad(with_k) < 2.0 * (max(np.abs(k_ugpg2)) * G_PER_UG) ** 2
    tilt = np.arccos(f_true @ f_meas / np.linalg.norm(f_true) / np.linalg.norm(f_meas))
    assert tilt > 1e-4
    assert up_error_rad(older) == pytest.approx(tilt, rel=1e-3)
