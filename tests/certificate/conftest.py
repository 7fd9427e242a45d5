"""A short simulated unit, ingested and processed once for the certificate tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.core.session import load_session_file
from pipeline.ingest.stage import ingest
from pipeline.process.stage import ProcessOptions, process
from pipeline.sim.config import SimConfig
from pipeline.sim.faults import FaultSpec
from pipeline.sim.stage import simulate_to_file

#: The simulated unit's gyro biases [deg/h] (the truth the report shows beside the estimates).
TRUE_BIAS_DPH = (0.6, -1.1, 0.9)


@pytest.fixture(scope="session")
def processed(tmp_path_factory) -> Path:
    """A 300 s processed archive with two injected line faults (CRC, duplicate)."""
    tmp = tmp_path_factory.mktemp("certificate")
    dump = tmp / "unit-7.bin"
    simulate_to_file(SimConfig(duration_s=300.0, seed=7, gyro_bias_dph=TRUE_BIAS_DPH,
                               serial="SN-0007", unit="FOG-T", start_utc="2026-03-04T05:06:07Z"),
                     dump, faults=FaultSpec(corrupt=1, duplicate=1, seed=3))
    raw = tmp / "unit-7.mcap"
    # the operator's session file, read by the product's own loader (procedure and operator are
    # keys only a session file gives; the operator is left out, for the page to say so)
    stand = tmp / "stand.session.toml"
    stand.write_text('unit = "FOG-T"\nserial = "SN-0007"\nlatitude_deg = 55.75\n'
                     'longitude_deg = 37.62\nheight_m = 156.0\nheading_ref_deg = 0.0\n'
                     'procedure = "TP-17"\nprocedure_revision = "C"\n')  # no operator
    ingest(dump, raw, session=load_session_file(stand), start_utc="2026-03-04T05:06:07Z")
    out = tmp / "unit-7.processed.mcap"
    process(raw, out, ProcessOptions())
    return out
