"""File formats (issue 15): one declaration per format checks the files, gives their JSON Schema and their docs page."""

import json
import tomllib
from importlib import resources
from pathlib import Path

import jsonschema
import pytest
from test_cli import cli

from pendulab import experiment
from pendulab.errors import ConfigError
from pendulab.experiment.schema import EXPERIMENT, file_format, reference_page
from pendulab.io.config import json_schema, validate
from pendulab.systems import MECHANISMS, SYSTEMS

ROOT = Path(__file__).parents[1]


def schema_of(kind, model=None):
    title, declaration, doc = file_format(kind, model)
    return json_schema(declaration, title, doc)


def test_docs_page_is_generated_from_the_declarations():
    page = (ROOT / "docs" / "schema.md").read_text()
    assert page == reference_page(), ("docs/schema.md is stale: python -c \"from pendulab.experiment.schema import "
                                      "reference_page; print(reference_page(), end='')\" > docs/schema.md")
    for key in ("sample_rate", "encoder_ppr", "delay_samples", "[[disturbance]]", "[[joints]]", "[parameters.NAME]"):
        assert key in page


def test_every_shipped_file_satisfies_its_json_schema():
    """What pendulab accepts, an editor checking against the printed schema accepts too."""
    exp = jsonschema.Draft202012Validator(schema_of("experiment"))
    folder = Path(str(resources.files("pendulab.experiments")))
    for name in experiment.shipped_experiments():
        exp.validate(tomllib.loads((folder / f"{name}.toml").read_text()))
    mech = jsonschema.Draft202012Validator(schema_of("mechanism"))
    for f in MECHANISMS.glob("*/mechanism.toml"):
        mech.validate(tomllib.loads(f.read_text()))
    for system in SYSTEMS.values():
        by_name = jsonschema.Draft202012Validator(schema_of("parameters", system.id))
        generic = jsonschema.Draft202012Validator(schema_of("parameters"))
        for name in system.parameter_sets:
            path = system.parameter_files.get(name) or Path(str(resources.files("pendulab.params"))) / (
                system.params_folder or system.id) / f"{name}.toml"
            data = tomllib.loads(Path(path).read_text())
            by_name.validate(data)
            generic.validate(data)


def test_every_shipped_file_passes_pendulabs_own_check():
    """Shipped files are not checked when read (that would import pydantic at every start): they are checked here."""
    from pendulab.params import declaration
    from pendulab.systems.mechanism import MECHANISM

    folder = Path(str(resources.files("pendulab.experiments")))
    for name in experiment.shipped_experiments():
        validate(tomllib.loads((folder / f"{name}.toml").read_text()), EXPERIMENT, name)
    for f in MECHANISMS.glob("*/mechanism.toml"):
        validate(tomllib.loads(f.read_text()), MECHANISM, str(f))
    for system in SYSTEMS.values():
        for name in system.parameter_sets:
            path = system.parameter_files.get(name) or Path(str(resources.files("pendulab.params"))) / (
                system.params_folder or system.id) / f"{name}.toml"
            validate(tomllib.loads(Path(path).read_text()), declaration(system), str(path))


def test_the_json_schema_rejects_what_pendulab_rejects():
    exp = jsonschema.Draft202012Validator(schema_of("experiment"))
    for bad in ({"simulation": {"durration": 1.0}}, {"simulation": {"duration": "long"}},
                {"sensors": {"encoder_ppr": 2.5}}, {"controller": {"Q": True}}):
        assert not exp.is_valid(bad)
        with pytest.raises(ConfigError):
            validate(bad, EXPERIMENT)
    params = jsonschema.Draft202012Validator(schema_of("parameters", "furuta"))
    assert not params.is_valid({"parameters": {"mm1": {"value": 1.0, "unit": "kg"}}})
    properties = schema_of("parameters", "furuta")["$defs"]
    assert any("m1" in d.get("properties", {}) for d in properties.values())


@pytest.mark.parametrize("kind", ["experiment", "parameters", "mechanism"])
def test_schema_command_prints_the_json_schema(kind):
    run = cli("schema", kind)
    assert json.loads(run.stdout) == json.loads(json.dumps(schema_of(kind)))


@pytest.mark.parametrize("args, message", [
    (["schema", "experimnt"], "unknown key 'experimnt'; did you mean 'experiment'"),
    (["schema", "mechanism", "--model", "furuta"], "only the parameters schema depends on a system"),
    (["schema", "parameters", "--model", "nope"], "unknown key 'nope'"),
])
def test_schema_command_bad_input(args, message):
    run = cli(*args, check=False)
    assert run.returncode == 2 and message in run.stderr and len(run.stderr.strip().splitlines()) == 1, run.stderr
