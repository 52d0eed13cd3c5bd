"""The commands' persistent compilation cache: where it goes, off, and that JAX fills it."""

from __future__ import annotations

import os
import subprocess
import sys

import jax
import pytest

from vehrecon_jax import compile_cache
from vehrecon_jax.cli import build_parser


@pytest.fixture
def clean_environment(monkeypatch):
    for name in (compile_cache.ENVIRONMENT_VARIABLE, compile_cache.JAX_ENVIRONMENT_VARIABLE):
        monkeypatch.delenv(name, raising=False)
    before = jax.config.jax_compilation_cache_dir
    yield monkeypatch
    jax.config.update("jax_compilation_cache_dir", before)


def test_the_folder_comes_from_the_flag_then_the_environment_then_jax_then_the_default(
    clean_environment, tmp_path
):
    env = clean_environment
    env.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compile_cache.resolve_folder() == tmp_path / "xdg" / "vehrecon_jax" / "xla"
    env.setenv(compile_cache.JAX_ENVIRONMENT_VARIABLE, str(tmp_path / "jax"))
    assert compile_cache.resolve_folder() == tmp_path / "jax"
    env.setenv(compile_cache.ENVIRONMENT_VARIABLE, str(tmp_path / "ours"))
    assert compile_cache.resolve_folder() == tmp_path / "ours"
    assert compile_cache.resolve_folder(str(tmp_path / "flag")) == tmp_path / "flag"
    for off in ("off", "OFF", "0", "none"):
        assert compile_cache.resolve_folder(off) is None
    env.setenv(compile_cache.ENVIRONMENT_VARIABLE, "off")
    assert compile_cache.resolve_folder() is None
    assert compile_cache.resolve_folder(str(tmp_path / "flag")) == tmp_path / "flag"


def test_enable_points_jax_and_child_processes_at_the_folder_and_off_removes_it(
    clean_environment, tmp_path
):
    folder = compile_cache.enable(str(tmp_path / "cache"))
    assert folder == tmp_path / "cache"
    assert jax.config.jax_compilation_cache_dir == str(folder)
    assert os.environ[compile_cache.JAX_ENVIRONMENT_VARIABLE] == str(folder)
    assert compile_cache.enable("off") is None
    assert jax.config.jax_compilation_cache_dir is None
    assert compile_cache.JAX_ENVIRONMENT_VARIABLE not in os.environ
    assert os.environ[compile_cache.ENVIRONMENT_VARIABLE] == "off"


def test_the_flag_is_accepted_before_and_after_the_command():
    parser = build_parser("info")
    assert parser.parse_args(["--compile-cache", "off", "info"]).compile_cache == "off"
    assert parser.parse_args(["info", "--compile-cache", "/x"]).compile_cache == "/x"
    assert parser.parse_args(["info"]).compile_cache is None


def test_a_process_pointed_at_the_folder_writes_its_compiled_program_there(tmp_path):
    """The environment that :func:`enable` leaves is what a child (a Dask worker) reads."""
    env = dict(os.environ)
    env[compile_cache.ENVIRONMENT_VARIABLE] = str(tmp_path / "cache")
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    code = (
        "from vehrecon_jax import compile_cache; compile_cache.enable(); "
        "import jax, jax.numpy as jnp; jax.jit(lambda x: jnp.sin(x) * 3)(jnp.ones(7))"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
    assert any((tmp_path / "cache").iterdir())
