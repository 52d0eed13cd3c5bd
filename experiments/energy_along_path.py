"""Is a miss a search failure or the energy's choice? The energy terms along estimate -> truth.

For each ``FRAME:ROW`` (a label row of a rendered root), the frame is reconstructed with a run's
``config.toml`` and key (as ``vehrecon reconstruct`` did), the estimate matched to the label is
taken, and every active energy term (unweighted) is evaluated at states on the straight line from
the estimate (alpha 0) through the true pose (alpha 1) to alpha 1.5, with the estimate's shape
coefficients throughout. If the total is lower at the truth than at the estimate, the sampler
missed a better state (search); if it is higher, the energy prefers the wrong pose (weights,
noise model, a term's bias). docs/results.md, Part 0d, used it to find the wireframe term's
scale-depth trade and the weak 3D term at range.

    python experiments/energy_along_path.py --run /tmp/ablation_gt/runs/full --root /tmp/bench \\
        000035:2 000034:2
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", required=True, help="run folder with config.toml (a variant's)")
    parser.add_argument("--root", required=True, help="the KITTI-layout root it reconstructed")
    parser.add_argument("--steps", type=int, default=16, help="states on the line (default 16)")
    parser.add_argument("cases", nargs="+", metavar="FRAME:ROW", help="label rows to inspect")
    args = parser.parse_args(argv)

    import jax

    from vehrecon_jax.config import load_config
    from vehrecon_jax.data.kitti import KittiDataset
    from vehrecon_jax.energy.total import active_terms, energy_terms, weight
    from vehrecon_jax.eval.matching import match_by_iou
    from vehrecon_jax.geometry.label_pose import label_pose_to_state
    from vehrecon_jax.pipeline import reconstructor_for
    from vehrecon_jax.runs.frames import frame_key
    from vehrecon_jax.state import VehicleState

    config = load_config(f"{args.run}/config.toml")
    reconstructor = reconstructor_for(config)
    model, energy_config = reconstructor.model, reconstructor.energy_config
    names = active_terms(energy_config)

    @jax.jit
    def terms_of(states, observation):
        def one(state):
            values = energy_terms(state, observation, model, energy_config)
            return jax.numpy.stack([values[name] for name in names])

        return jax.vmap(one)(states)

    dataset = KittiDataset(args.root)
    for case in args.cases:
        frame_id, row = case.split(":")
        row = int(row)
        frame = dataset.frame(frame_id)
        left, right = frame.load_stereo()
        calib, labels = frame.load_calib(), frame.load_labels()
        result = reconstructor.reconstruct_frame(
            left, right, calib, key=frame_key(config.seed, frame_id), labels=labels
        )
        boxes = np.array([e.detection.box for e in result.estimates]).reshape(-1, 4)
        pairs = match_by_iou(boxes, np.array([label.bbox for label in labels]))
        matched = [p[0] for p in pairs if p[1] == row]
        if not matched:
            print(f"\n{case}: no estimate matched to this label row")
            continue
        index = matched[0]
        estimate = result.estimates[index]
        t_true, theta_true = label_pose_to_state(
            result.layout.frame, calib.rig, labels[row].location, labels[row].rotation_y
        )
        t_est = np.asarray(estimate.state.translation, np.float64)
        theta_est = float(estimate.state.heading)
        shape = np.asarray(estimate.state.shape, np.float64)
        alphas = np.linspace(0.0, 1.5, args.steps)
        turn = np.angle(np.exp(1j * (theta_true - theta_est)))
        translation = np.array([t_est + a * (t_true - t_est) for a in alphas] + [t_true])
        heading = np.append(theta_est + alphas * turn, theta_true)
        states = VehicleState.create(
            translation, heading, np.repeat(shape[None], len(heading), axis=0)
        )
        values = np.asarray(terms_of(states, result.observations[index]), np.float64)
        along, truth = values[:-1], values[-1]
        weights = np.array([weight(energy_config, t) for t in names])
        gap = np.linalg.norm(t_true - t_est)
        print(f"\n{case}: estimate {t_est.round(2)} m, truth {t_true.round(2)} m ({gap:.2f} m)")
        print("alpha " + " ".join(f"{t:>11s}" for t in names) + "  weighted total")
        for alpha, row_values in zip(alphas, along, strict=True):
            cells = " ".join(f"{v:11.3f}" for v in row_values)
            print(f"{alpha:5.2f} {cells}  {float(row_values @ weights):14.3f}")
        cells = " ".join(f"{v:11.3f}" for v in truth)
        print(f"truth {cells}  {float(truth @ weights):14.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
