"""Figures of CNN training: the learning curve (losses and validation figures per epoch)."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from vehrecon_jax.data.atomic import atomic_write_bytes  # noqa: E402

#: Validation figures of :mod:`vehrecon_jax.cnn.metrics` drawn in the right panel.
FIGURES = (
    ("viewpoint_acc_22_5", "viewpoint within 22.5 deg"),
    ("type_top1", "type top-1"),
    ("keypoint_pck_0_1", "keypoint PCK@0.1"),
)


def learning_curve(history: list[dict], path, title: str = "") -> None:
    """Writes a PNG: training and validation loss (left, log scale) and the validation figures
    (right) against the epoch, from ``history.json``'s records."""
    if not history:
        raise ValueError("empty training history")
    epochs = [h["epoch"] for h in history]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    left.plot(epochs, [h["train_loss"] for h in history], "o-", label="training loss")
    left.plot(epochs, [h["val_loss"] for h in history], "s-", label="validation loss")
    left.set_yscale("log")
    left.set_xlabel("epoch")
    left.set_ylabel("loss")
    left.grid(alpha=0.3)
    left.legend()
    for key, label in FIGURES:
        if key in history[0]:
            right.plot(epochs, [100 * h[key] for h in history], "o-", label=label)
    right.set_xlabel("epoch")
    right.set_ylabel("validation %")
    right.set_ylim(0, 100)
    right.grid(alpha=0.3)
    right.legend()
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(Path(path), buffer.getvalue())
