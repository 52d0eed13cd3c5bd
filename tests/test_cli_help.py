"""What `vehrecon --help` and every subcommand's help look like: plain text, every option
explained, defaults shown; the top-level help imports no heavy library; no INFO lines from jax."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

import pytest

from vehrecon_jax import cli
from vehrecon_jax.commands import MODULES, SUMMARIES

REST_MARKUP = re.compile(r"``|:(mod|func|class|meth|attr|data|obj|exc|ref):`|\*\*|`")


def _subparsers(parser):
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


@pytest.fixture(scope="module")
def full_parser():
    return cli.build_parser()


def test_every_command_is_listed_with_its_summary(full_parser):
    choices = _subparsers(full_parser).choices
    assert list(choices) == list(MODULES) == list(SUMMARIES)
    for name, action in zip(choices, _subparsers(full_parser)._choices_actions, strict=True):
        assert action.help == SUMMARIES[name]


@pytest.mark.parametrize("name", list(MODULES))
def test_help_is_plain_text_with_every_option_explained(full_parser, name):
    sub = _subparsers(full_parser).choices[name]
    text = sub.format_help()
    assert not REST_MARKUP.search(text), REST_MARKUP.search(text).group(0)
    for action in sub._actions:
        assert action.help and action.help.strip(), f"{name} {action.option_strings} has no help"
        if action.option_strings and action.nargs != 0 and action.default not in (None, ""):
            assert "default" in action.help.lower(), f"{name} {action.option_strings}"


def test_plain_text_takes_out_rest_markup():
    text = "Uses :func:`~vehrecon_jax.a.b` and ``--cad DIR`` with **care**; see `x`::"
    assert cli.plain_text(text) == "Uses vehrecon_jax.a.b and --cad DIR with care; see 'x':"


def test_top_level_help_imports_no_heavy_library():
    code = (
        "import sys, contextlib, io; from vehrecon_jax import cli\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):\n"
        "    cli.main(['--help'])\n"
        "assert 'reconstruct' in out.getvalue()\n"
        "print('heavy:' + ','.join(m for m in ('jax', 'flax', 'cv2', 'trimesh', 'scipy', "
        "'matplotlib', 'numpy') if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "heavy:"


def test_verbose_flag_after_the_subcommand(capsys):
    assert cli.main(["config", "--plain", "-v"]) == 0
    assert "n_particles = 200" in capsys.readouterr().out


def test_no_info_line_from_jax_on_stderr():
    code = (
        "from vehrecon_jax.cli import configure_logging; configure_logging(False); "
        "import jax, jax.numpy as jnp; jax.devices(); print(float(jnp.ones(2).sum()))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "2.0"
    assert "INFO" not in result.stderr


def test_wrong_output_suffix_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["disparity", "--left", "a.png", "--right", "b.png", "--out", "d.jpg"])
    assert stop.value.code == 2
    assert "d.jpg: the file must end with .png" in capsys.readouterr().err


def test_file_system_error_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = cli.main(["learn-asm", "--out", str(blocker / "asset.npz")])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err


def test_learn_asm_limit_below_three_is_an_input_error(tmp_path, capsys):
    (tmp_path / "cad").mkdir()
    assert (
        cli.main(
            [
                "learn-asm",
                "--cad",
                str(tmp_path / "cad"),
                "--limit",
                "2",
                "--out",
                str(tmp_path / "a.npz"),
            ]
        )
        == 2
    )
    assert "--limit: needs at least 3 CAD models" in capsys.readouterr().err
