"""The options are declared once: simulate's come from the simulator's configuration fields,
every flag is the one the error mapping shows for a stage's field, and a Python caller of a
stage is told the field."""

from __future__ import annotations

import dataclasses

import pytest
import typer
from support.oracles import choose_span

from pipeline.cli.app import app, flag_message
from pipeline.cli.options import FLAGS
from pipeline.core.errors import PipelineError
from pipeline.core.fields import field_doc
from pipeline.sim.config import SimConfig
from pipeline.sim.faults import FaultSpec
from pipeline.sim.record import simulate_record


def _commands() -> dict:
    group = typer.main.get_command(app)
    return group.commands  # type: ignore[attr-defined]


def test_simulate_options_are_the_configuration_fields() -> None:
    params = {p.name: p for p in _commands()["simulate"].params}
    for cls in (SimConfig, FaultSpec):
        for field in dataclasses.fields(cls):
            doc = field_doc(field)
            assert doc is not None, field.name
            param = params[doc.flag or field.name]
            assert param.param_type_name == "option" and param.help == doc.help
    assert params["corrupt"].default == FaultSpec().corrupt
    assert params["duration_s"].default is None  # the preset's


def test_every_flag_is_the_one_the_error_mapping_shows() -> None:
    for name, command in _commands().items():
        for param in command.params:
            if param.param_type_name == "option":
                assert set(FLAGS[param.name].split("/")) == set(param.opts), (name, param.name)


def test_a_stage_names_the_field_and_the_cli_the_flag() -> None:
    record, _ = simulate_record(SimConfig(duration_s=2.0))
    with pytest.raises(PipelineError) as caught:
        choose_span(record, "fil", 1.0)
    assert caught.value.field == "gaps" and str(caught.value).startswith("gaps 'fil'")
    assert flag_message(caught.value) == "--gaps 'fil': expected fill, span or refuse"
    out = PipelineError("fleet: /data/fleet.csv: expected a .parquet path", field="fleet")
    assert flag_message(out) == "--fleet: /data/fleet.csv: expected a .parquet path"
    assert flag_message(PipelineError("output: a.txt: expected", field="output")) \
        == "-o/--output: a.txt: expected"
    assert flag_message(PipelineError("no field here")) == "no field here"
