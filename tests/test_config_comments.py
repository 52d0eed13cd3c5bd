"""`vehrecon config` documents every field: comment, unit, default; the output is a valid config."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from vehrecon_jax import config as config_module
from vehrecon_jax.cli import main
from vehrecon_jax.config import Config, from_dict, load_config
from vehrecon_jax.config_comments import dumps_commented_toml, field_comments, field_unit


def _sections():
    return [Config] + [
        type(getattr(Config(), f.name))
        for f in dataclasses.fields(Config)
        if dataclasses.is_dataclass(getattr(Config(), f.name))
    ]


@pytest.mark.parametrize("cls", _sections(), ids=lambda c: c.__name__)
def test_every_field_has_a_comment(cls):
    comments = field_comments(cls)
    assert set(comments) == {f.name for f in dataclasses.fields(cls)}
    missing = [name for name, text in comments.items() if not text.strip()]
    assert not missing, f"{cls.__name__} fields without a comment in config.py: {missing}"


def test_comments_come_from_the_source():
    comments = field_comments(config_module.SMCConfig)
    assert "paper: 200" in comments["n_particles"]
    # a comment block above a field belongs to it
    assert "front/back" in comments["front_back_seeds"]


def test_output_is_toml_that_reads_back_to_the_same_config(capsys):
    assert main(["config"]) == 0
    out = capsys.readouterr().out
    assert from_dict(Config, tomllib.loads(out)) == Config()
    lines = out.splitlines()
    for i, line in enumerate(lines):
        if " = " in line and not line.startswith("#"):
            k = i
            while k > 0 and lines[k - 1].startswith("# "):
                k -= 1
            block = " ".join(lines[k:i])
            assert block and "default" in block, line
    assert "(unit m; default 0.1)" in out or "[m] (default 0.1)" in out


def test_changed_values_are_marked(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[smc]\nn_particles = 100\n")
    text = dumps_commented_toml(load_config(path))
    index = text.splitlines().index("n_particles = 100")
    assert "changed; default 200" in text.splitlines()[index - 1]


def test_units_from_names():
    assert field_unit("max_depth_m") == "m" and field_unit("heading_interval_deg") == "deg"
    assert field_unit("n_particles") == ""
