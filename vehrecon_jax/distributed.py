"""Dataset-scale reconstruction: the frames of a run spread over Dask distributed workers.

Frames are independent (each has its own PRNG key, derived from the seed and the frame id by
:func:`vehrecon_jax.runs.frames.frame_key`), so a run is one task per frame and the
outputs do not depend on which worker ran which frame, nor in which order: they are the serial
run's outputs. Each task runs
:func:`vehrecon_jax.runs.frames.reconstruct_frame_task` on a worker, which takes its
:class:`~vehrecon_jax.pipeline.Reconstructor` from :func:`~vehrecon_jax.pipeline.reconstructor_for`,
cached per config and process: the shape model and CNN are loaded, and the energy compiled, once
per worker process, then reused by every frame that worker runs.

Where the files are
    Workers read ``ROOT`` and write ``OUT`` themselves (atomically, as the serial run does), so
    both paths, and every path in the config (shape model, CNN weights, detection files), must
    name the same files on every worker: the same machine (``--workers N``, a local cluster) or
    a shared file system (``--scheduler ADDRESS``, workers started with ``dask worker ADDRESS``
    in an environment where ``vehrecon_jax`` is installed). Only small summaries travel back.

Workers are processes with one thread each: JAX already uses the cores of a process for one
frame, and one frame per process keeps the memory of a worker to one frame's.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator, Sequence
from pathlib import Path

from vehrecon_jax.config import Config
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.frames import reconstruct_frame_task

log = logging.getLogger(__name__)


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator:
    """A Dask client: connected to ``scheduler`` (an address such as ``tcp://host:8786``), or
    to a local cluster of ``workers`` single-threaded worker processes started for the run and
    closed after it."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        # dask is an optional extra: --workers/--scheduler are the only users
        raise InputError(
            "--workers/--scheduler",
            "distributed runs need the optional Dask extra: "
            "pip install 'vehrecon_jax[distributed]' "
            "(or pip install 'dask[distributed]')",
        ) from None
    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    if workers is None or workers < 1:
        raise ValueError(f"a local cluster needs at least one worker, got {workers!r}")
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            # The scheduler's HTTP server binds 8787 even without a dashboard and only warns
            # when another cluster holds it (an error where warnings are errors, as in the
            # tests): a free port chosen by the system avoids the clash.
            dashboard_address=":0",
            silence_logs=logging.WARNING,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def reconstruct_frames_distributed(
    client,
    root: str | Path,
    frame_ids: Sequence[str],
    config: Config,
    out: str | Path,
    pictures: bool = False,
    progress=None,
) -> Iterator[dict]:
    """Submits one task per frame and yields their results as they complete (any order).

    ``progress``, if given, is called with each result (e.g. a tqdm bar's update). Tasks are
    never retried on another worker after a crash of theirs (``retries=0``): a frame that kills
    its worker raises here, as it would stop the serial run.
    """
    from dask.distributed import as_completed

    root, out = str(Path(root).resolve()), str(Path(out).resolve())
    futures = [
        client.submit(
            reconstruct_frame_task,
            root,
            frame_id,
            config,
            out,
            pictures,
            key=f"vehrecon-frame-{frame_id}",
            pure=False,
            retries=0,
        )
        for frame_id in frame_ids
    ]
    for future in as_completed(futures):
        result = future.result()
        if progress is not None:
            progress(result)
        yield result
