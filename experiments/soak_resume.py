"""Soak test of ``vehrecon reconstruct --resume``: a run killed (SIGKILL, the whole process group:
main process, Dask scheduler and workers) at random moments several times and resumed each time
must end with exactly the outputs of an uninterrupted run.

    python experiments/soak_resume.py --root SCENES --out /tmp/soak --kills 6 --workers 2 \\
        --seed 7 -- --variant base_s_p_o --detector labels --cnn-weights none

Everything after ``--`` is passed to both runs of ``vehrecon reconstruct``. Writes
``OUT/whole`` (uninterrupted), ``OUT/killed`` (killed and resumed) and ``OUT/soak.json``: the
kill times, how many frames each resume found done, the comparison
(:func:`vehrecon_jax.runs.compare.tree_differences`, empty when nothing was lost or different),
and any process left running after a kill.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.runs.compare import tree_differences


def _command(args, out: Path, resume: bool) -> list[str]:
    command = [sys.executable, "-m", "vehrecon_jax.cli", "reconstruct", "--root", str(args.root)]
    command += ["--out", str(out), "--workers", str(args.workers), *args.reconstruct]
    return command + (["--resume"] if resume else [])


def _manifests(out: Path) -> int:
    folder = out / "manifest"
    return len(list(folder.glob("*.json"))) if folder.is_dir() else 0


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, required=True, help="KITTI-layout scenes")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--kills", type=int, default=6, help="how many times to kill the run")
    parser.add_argument("--workers", type=int, default=2, help="Dask worker processes")
    parser.add_argument("--seed", type=int, default=7, help="seed of the kill times")
    parser.add_argument(
        "--min-s", type=float, default=20.0, help="shortest time a run lives before its kill"
    )
    parser.add_argument(
        "--max-s", type=float, default=90.0, help="longest time a run lives before its kill"
    )
    parser.add_argument("reconstruct", nargs=argparse.REMAINDER, help="-- reconstruct options")
    args = parser.parse_args(argv)
    if args.reconstruct[:1] == ["--"]:
        args.reconstruct = args.reconstruct[1:]
    rng = random.Random(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    whole, killed = args.out / "whole", args.out / "killed"

    started = time.perf_counter()
    kills = []
    for k in range(args.kills):
        process = subprocess.Popen(
            _command(args, killed, resume=k > 0),
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        before = _manifests(killed)
        wait = rng.uniform(args.min_s, args.max_s)
        try:
            process.wait(timeout=wait)
            finished = True
        except subprocess.TimeoutExpired:
            finished = False
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        time.sleep(2.0)
        left = _group_alive(process.pid)
        if left:  # the check would fail anyway; do not leave workers behind
            os.killpg(process.pid, signal.SIGKILL)
        kills.append(
            {
                "after_s": round(wait, 1),
                "finished_before_kill": finished,
                "frames_done_before": before,
                "frames_done_after": _manifests(killed),
                "processes_left_after_kill": left,
            }
        )
        print(f"kill {k + 1}: after {wait:.0f} s, frames done {before} -> {_manifests(killed)}")
        if finished:
            break
    final = subprocess.run(_command(args, killed, resume=True), capture_output=True, text=True)
    interrupted_s = time.perf_counter() - started
    print(final.stdout.strip().splitlines()[-1] if final.stdout.strip() else final.stderr[-500:])

    started = time.perf_counter()
    reference = subprocess.run(_command(args, whole, resume=False), capture_output=True, text=True)
    whole_s = time.perf_counter() - started
    differences = tree_differences(whole, killed)
    report = {
        "command": " ".join(_command(args, Path("OUT"), resume=True)),
        "kills": kills,
        "final_resume_exit": final.returncode,
        "uninterrupted_exit": reference.returncode,
        "frames": _manifests(whole),
        "killed_and_resumed_seconds": round(interrupted_s, 1),
        "uninterrupted_seconds": round(whole_s, 1),
        "differences": differences,
        "same": not differences and final.returncode == reference.returncode,
    }
    atomic_write_text(args.out / "soak.json", json.dumps(report, indent=2) + "\n")
    print(f"{len(differences)} differences; report: {args.out / 'soak.json'}")
    return 0 if report["same"] else 1


if __name__ == "__main__":
    sys.exit(main())
