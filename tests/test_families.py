"""The actuator families (geometry/families.py): what the registry promises, and a third family through the chain."""

import dataclasses
import json

import pytest
import xarray as xr

import pipeline
from geometry.families import AXISYMMETRIC_GEOMETRY, FAMILIES, Family, family, geometry_class
from geometry.plunger import PlungerGeometry


@dataclasses.dataclass(frozen=True)
class ShortPlunger(PlungerGeometry):
    """A third family for the test: the library's plunger with a 20 mm armature, its files and config its own."""

    l_armature_m: float = 20e-3
    name: str = "short_plunger"


def test_every_family_supplies_what_the_chain_reads_of_it():
    """Each record names a symmetry and a motion; each axisymmetric family's dimensions carry what the axisymmetric
    chain reads (mesh, stops, coil, armature, pole face) and the family's own name (its files are named so)."""
    assert list(FAMILIES)[0] == "hinged" and FAMILIES["hinged"].symmetry == "planar"
    for f in FAMILIES.values():
        if f.symmetry == "axisymmetric":
            geom = geometry_class(f)()
            assert geom.name == f.name and all(hasattr(geom, a) for a in AXISYMMETRIC_GEOMETRY), f.name
    with pytest.raises(KeyError, match="no actuator family 'nope' \\(one of hinged, plunger"):
        family("nope")
    with pytest.raises(ValueError, match="symmetry one of"):
        Family("x", "spherical", "translation", None, (), "")


@pytest.mark.slow
def test_a_third_family_is_its_dimensions_and_one_record(tmp_path, capsys, monkeypatch):
    """Registered with one record (its dimensions' class here in the test), a third axisymmetric family goes through
    tables, fit, static with its own config table and simulate, into files named after it; its shorter armature
    gives another table than the plunger's (P1, 4 gaps)."""
    monkeypatch.setitem(FAMILIES, "short_plunger", Family(
        "short_plunger", "axisymmetric", "translation", f"{__name__}:ShortPlunger", ("coil",), "a test family"))
    out = tmp_path / "d"
    for fam in ("short_plunger", "plunger"):
        rc = pipeline.main(["tables", "--actuator", fam, "--gaps", "4", "--order", "1", "--workers", "1",
                            "--out", str(out), "--json"])
        assert rc == 0 and json.loads(capsys.readouterr().out)["actuator"] == fam
    with xr.open_dataset(out / "fea_short_plunger.nc") as a, xr.open_dataset(out / "fea_plunger.nc") as b:
        assert a.attrs["actuator"] == "short_plunger" and json.loads(a.attrs["geometry"])["l_armature_m"] == 20e-3
        assert abs(float(a.force_N[0, 5]) / float(b.force_N[0, 5]) - 1.0) > 1e-3
    rc = pipeline.main(["fit", "--actuator", "short_plunger", "--tables", str(out), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["actuator"] == "short_plunger" and (out / "lpm_short_plunger.json").exists()
    assert (out / "lookup_short_plunger.nc").exists() and (out / "fluxdat_short_plunger.h").exists()
    rc = pipeline.main(["simulate", "--actuator", "short_plunger", "--model", str(out), "--out", str(out / "sim"),
                        "--json"])
    sim = json.loads(capsys.readouterr().out)
    assert rc == 0 and (out / "sim" / "pullin_short_plunger.json").exists() and sim["ours"]["first_contact_s"] > 0
    # its config table, and the plunger's table refused as its own
    cfg = tmp_path / "c.toml"
    cfg.write_text("[actuator]\nfamily = \"short_plunger\"\n[short_plunger]\nl_armature_m = 0.022\n")
    rc = pipeline.main(["static", "--config", str(cfg), "--gap-mm", "1", "--current-A", "1", "--element-order",
                        "1", "--mesh-scale", "2", "--json"])
    assert rc == 0 and json.loads(capsys.readouterr().out)["actuator"] == "short_plunger"
    (out / "fea_plunger.nc").replace(out / "fea_short_plunger.nc")
    rc = pipeline.main(["fit", "--actuator", "short_plunger", "--tables", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "not a short_plunger table" in err and len(err.strip().splitlines()) == 1
