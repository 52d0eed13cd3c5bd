"""Frames per second of ``vehrecon synth`` for 1242x375 stereo frames with 5 vehicles.

    .venv/bin/python experiments/synth_speed.py --frames 10

Times the whole per-frame work of the command (sampling, both views, LiDAR sweep, labels, writing
every file) for frames with exactly 5 vehicles from the ApolloCar3D + Gazebo meshes, after one
warm-up frame. Reports wall time and process CPU time (the machine is shared: wall time includes
waiting for the two cores) and the load average, in docs/synth/speed.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from vehrecon_jax.synth.frame import SynthConfig, make_frame
from vehrecon_jax.synth.labels import frame_labels
from vehrecon_jax.synth.vehicles import load_vehicle_library
from vehrecon_jax.synth.writer import make_folders, write_frame

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VEHRECON_SHARED", ROOT / ".." / "shared"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "synth" / "speed.json")
    args = parser.parse_args()
    library = load_vehicle_library(
        [SHARED / "data" / "cad" / "apollocar3d", SHARED / "data" / "cad" / "gazebo"]
    )
    config = SynthConfig(min_vehicles=5, max_vehicles=5)
    wall, cpu, vehicles = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        training = make_folders(Path(tmp))
        for index in range(args.frames + 1):
            t0, c0 = time.perf_counter(), time.process_time()
            frame = make_frame(np.random.default_rng([0, index]), library, config)
            labels, records = frame_labels(frame, config.intrinsics)
            write_frame(training, f"{index:06d}", frame, labels, records, config.intrinsics)
            if index:  # the first frame warms caches (noise tiles, imports)
                wall.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
                vehicles.append(len(frame.vehicles))
    result = {
        "command": f"experiments/synth_speed.py --frames {args.frames}",
        "frames": args.frames,
        "vehicles_per_frame": vehicles,
        "wall_seconds_per_frame_mean": float(np.mean(wall)),
        "wall_frames_per_second": float(1.0 / np.mean(wall)),
        "cpu_seconds_per_frame_mean": float(np.mean(cpu)),
        "load_average_1min_at_end": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
