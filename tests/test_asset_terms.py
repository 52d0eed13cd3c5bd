"""Every shipped asset has its terms written down, they agree with its data card, and the package
metadata declares the non-commercial part."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import pytest

from vehrecon_jax.asset_terms import ASSETS, MIT, NON_COMMERCIAL, terms_of
from vehrecon_jax.cli import main

ROOT = Path(__file__).resolve().parents[1]
ASSET_DIR = Path(str(resources.files("vehrecon_jax") / "assets"))


def test_every_asset_entry_has_terms():
    names = {p.name for p in ASSET_DIR.iterdir() if not p.name.startswith((".", "_"))}
    for name in names:
        assert terms_of(name).terms in (MIT, NON_COMMERCIAL), name
    listed = {n for n in names if not n.endswith(".report.json")}
    assert listed == set(ASSETS)


@pytest.mark.parametrize("name", sorted(ASSETS))
def test_terms_agree_with_the_data_card(name):
    card = (ROOT / "data_cards" / ASSETS[name].data_card).read_text().lower()
    says_non_commercial = "non-commercial" in card and "derived from" in card
    assert says_non_commercial == (ASSETS[name].terms == NON_COMMERCIAL), name


def test_metadata_declares_mit_and_the_non_commercial_assets():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == f"MIT AND {NON_COMMERCIAL}"
    assert {"LICENSE", "NOTICE"} <= set(project["license-files"])
    notice = (ROOT / "NOTICE").read_text()
    for name, terms in ASSETS.items():
        assert name in notice
        section = notice.index("2. Assets for NON-COMMERCIAL")
        assert (notice.index(name) > section) == (terms.terms == NON_COMMERCIAL), name
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def test_info_lists_the_assets(capsys):
    assert main(["info", "--assets"]) == 0
    out = capsys.readouterr().out
    assert "cnn_narrow_scene_templates" in out and "NON-COMMERCIAL" in out
