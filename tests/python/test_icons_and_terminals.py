"""What tools show of an FMU besides its variables: the model's drawing as each archive's icon (FMI 2.0's model.png
at the archive's root, which fmpy's GUI and web app display; FMI 3.0's terminalsAndIcons/icon.png), and FMI 3.0's
terminals, which let a system tool wire the plant's state to the controller's inputs and the torque and hold back
in one connection each. Checked against fmpy's own schema of terminalsAndIcons.xml and fmpy's reading of the
descriptions (a parser this project did not write)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import fmpy
import matplotlib.image
import pytest
from fmpy import read_model_description
from lxml import etree

from conftest import FMU_DIR, REPO_ROOT, fmu_path

MODELS = ("SegwayPlant", "SegwayController", "Segway")
DRAWING = REPO_ROOT / "docs" / "model.png"
SCHEMA = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3TerminalsAndIcons.xsd"


def fmi3_path(identifier: str) -> Path:
    path = FMU_DIR / "fmi3" / f"{identifier}.fmu"
    assert path.is_file(), f"{path} is missing: pack the FMUs with `cargo run --release`"
    return path


def member(archive: Path, name: str) -> bytes:
    with zipfile.ZipFile(archive) as z:
        return z.read(name)


def unit(variable) -> str | None:
    """A variable's unit, its own or its declared type's (the FMI 3.0 descriptions give it by type)."""
    return variable.unit or (variable.declaredType.unit if variable.declaredType is not None else None)


def terminals(identifier: str) -> dict[str, tuple[str, list[str]]]:
    """{terminal name: (terminal kind, [member variable names])} of the FMI 3.0 archive of `identifier`."""
    root = etree.fromstring(member(fmi3_path(identifier), "terminalsAndIcons/terminalsAndIcons.xml"))
    return {t.get("name"): (t.get("terminalKind"), [m.get("variableName") for m in t.iter("TerminalMemberVariable")])
            for t in root.iter("Terminal")}


@pytest.mark.parametrize("identifier", MODELS)
def test_every_archive_shows_the_drawing_of_the_model_as_its_icon(identifier):
    drawing = DRAWING.read_bytes()
    assert member(fmu_path(identifier), "model.png") == drawing, "FMI 2.0: model.png at the archive's root"
    assert member(fmi3_path(identifier), "terminalsAndIcons/icon.png") == drawing, "FMI 3.0: terminalsAndIcons/icon.png"
    image = matplotlib.image.imread(io.BytesIO(drawing), format="png")
    height, width = image.shape[:2]
    assert 100 <= width <= 1024 and 100 <= height <= 1024, f"an icon of {width}x{height} pixels"
    assert image[..., :3].std() > 0.05, "the icon is not a blank image"


@pytest.mark.parametrize("identifier", MODELS)
def test_terminals_and_icons_xml_is_valid_against_fmpys_schema(identifier):
    schema = etree.XMLSchema(etree.parse(str(SCHEMA)))
    document = etree.fromstring(member(fmi3_path(identifier), "terminalsAndIcons/terminalsAndIcons.xml"))
    assert schema.validate(document), schema.error_log


def test_the_terminals_wire_plant_and_controller_in_one_connection_each():
    plant, controller = terminals("SegwayPlant"), terminals("SegwayController")
    descriptions = {identifier: {v.name: v for v in read_model_description(str(fmi3_path(identifier))).modelVariables}
                    for identifier in ("SegwayPlant", "SegwayController")}
    # (terminal, the model whose members are outputs, the model whose members are inputs)
    for name, source, sink in (("state", "SegwayPlant", "SegwayController"),
                               ("actuation", "SegwayController", "SegwayPlant")):
        assert plant[name] == controller[name], f"{name}: the same kind and members on both sides"
        kind, members = plant[name]
        assert kind and members, name
        assert name != "state" or all(unit(descriptions[source][v]) for v in members), "the state carries units"
        for variable in members:
            out, into = descriptions[source][variable], descriptions[sink][variable]
            assert (out.causality, into.causality) == ("output", "input"), f"{name}.{variable}"
            assert (out.type, unit(out)) == (into.type, unit(into)), f"{name}.{variable}: the same type and unit"
    assert plant["state"][1] == ["x", "v", "theta", "omega"] and plant["actuation"][1] == ["torque", "hold"]
    # The closed loop offers its state the same way, as outputs.
    assert terminals("Segway") == {"state": plant["state"]}
