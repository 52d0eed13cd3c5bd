"""The vehrecon command line reads well and reports bad input in one line."""

from __future__ import annotations

import subprocess
import sys

from vehrecon_jax import cli


def test_help_lists_commands(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    assert "info" in out and "config" in out and "stereo" in out


def test_info_on_calib(kitti_data, capsys):
    assert cli.main(["info", str(kitti_data / "stereo2015_000046/calib/000046_10.txt")]) == 0
    out = capsys.readouterr().out
    assert "721.5377" in out and "0.53273" in out


def test_info_on_root(kitti_data, capsys):
    assert cli.main(["info", str(kitti_data / "object_vis")]) == 0
    assert "3 frames" in capsys.readouterr().out


def test_bad_input_exits_2_with_the_file(tmp_path, capsys):
    bad = tmp_path / "calib.txt"
    bad.write_text("P2: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    assert cli.main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "calib.txt" in err and "missing P3" in err


def test_console_script_runs():
    result = subprocess.run(
        [sys.executable, "-m", "vehrecon_jax.cli", "config"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "[smc]" in result.stdout and "n_particles = 200" in result.stdout


def test_info_reads_what_it_lists(kitti_data, capsys):
    assert cli.main(["info", str(kitti_data / "stereo2015_000046")]) == 0
    out = capsys.readouterr().out
    assert "left 1242x375" in out and "calib f 721.5 px" in out and "disp_occ_0 (" in out


def test_info_reports_files_it_cannot_read(tmp_path, capsys):
    import cv2
    import numpy as np

    root = tmp_path / "training"
    for folder in ("image_2", "image_3", "calib", "label_2"):
        (root / folder).mkdir(parents=True)
    cv2.imwrite(str(root / "image_2/000000.png"), np.zeros((20, 30, 3), np.uint8))
    cv2.imwrite(str(root / "image_3/000000.png"), np.zeros((20, 31, 3), np.uint8))
    (root / "calib/000000.txt").write_text("P2: 1 0 0 0 0 1 0 0 0 0 1 0\n")
    (root / "label_2/000000.txt").write_text("Car 0 0 0 1 2 3\n")
    assert cli.main(["info", str(tmp_path)]) == 2
    out = capsys.readouterr()
    assert "right image is 31x20, left 30x20" in out.out
    assert "missing P3" in out.out and "labels:" in out.out
    assert "1 of 1 frames have files that cannot be read" in out.err


_PIN_PROBE = """
import os, sys
from vehrecon_jax import cli
assert "numpy" not in sys.modules
cli.main([])  # prints the help; the pin happens first
import numpy  # noqa: F401  (loaded after the pin, so its BLAS reads the variables)
print("|".join(os.environ.get(name, "-") for name in cli.BLAS_THREAD_VARIABLES))
print(cli.pin_blas_threads())
"""


def _pin_probe(**env):
    import os

    clean = {k: v for k, v in os.environ.items() if k not in cli.BLAS_THREAD_VARIABLES}
    result = subprocess.run(
        [sys.executable, "-c", _PIN_PROBE],
        capture_output=True,
        text=True,
        check=True,
        env={**clean, **env},
    )
    return result.stdout.strip().splitlines()[-2:]


def test_cli_runs_blas_on_one_thread_as_dask_workers_do():
    # Serial runs must sum like the workers (docs/distributed.md): one BLAS thread.
    assert _pin_probe() == ["1|1|1", "False"]  # False: once NumPy is loaded it cannot act


def test_cli_keeps_a_blas_thread_count_the_user_set():
    assert _pin_probe(OPENBLAS_NUM_THREADS="2") == ["2|1|1", "False"]


def test_blas_pin_is_a_no_op_once_numpy_is_loaded():
    import os

    import numpy  # noqa: F401

    before = {name: os.environ.get(name) for name in cli.BLAS_THREAD_VARIABLES}
    assert cli.pin_blas_threads() is False
    assert {name: os.environ.get(name) for name in cli.BLAS_THREAD_VARIABLES} == before
