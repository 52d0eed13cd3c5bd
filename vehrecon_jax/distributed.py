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

Workers are processes with one Dask thread each (one frame per process keeps the memory of a
worker to one frame's); when a local cluster leaves one core per worker, each runs XLA with its
multi-threaded Eigen off (:func:`worker_environment`): XLA's default, a thread per core in every
process, oversubscribes the cores when several workers share a machine. Workers started by hand
for ``--scheduler`` run with the environment they are started in (docs/distributed.md).
"""

from __future__ import annotations

import contextlib
import logging
import os
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path

from vehrecon_jax.config import Config
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.frames import reconstruct_frame_task

log = logging.getLogger(__name__)


#: The XLA flag that turns its multi-threaded Eigen off; a user's own XLA_FLAGS naming it win.
SINGLE_THREAD_FLAG = "--xla_cpu_multi_thread_eigen=false"


def worker_cores(workers: int, cpus: int | None = None) -> int:
    """The cores each of ``workers`` local worker processes has to itself (at least one)."""
    cpus = cpus if cpus is not None else len(os.sched_getaffinity(0))
    return max(1, cpus // max(1, workers))


def worker_environment(workers: int, cpus: int | None = None) -> dict[str, str]:
    """The environment of each local worker process: ``XLA_FLAGS`` as here, plus
    :data:`SINGLE_THREAD_FLAG` when the workers leave a core or less to each
    (:func:`worker_cores`): XLA's default, a thread per core in every process, would
    oversubscribe them. (XLA has no flag for another thread count; with more cores per worker
    its default stays.)

    Measured on the project's 2-core machine (docs/distributed.md, 20 frames of the demo
    family): 2 workers with the flag 294.8 s, 1 worker 312.2 s, 2 workers without it 349.5 s,
    the serial run 297.9 s; the three distributed runs wrote the same labels byte for byte."""
    flags = os.environ.get("XLA_FLAGS", "").split()
    if worker_cores(workers, cpus) == 1 and not any(
        f.startswith("--xla_cpu_multi_thread_eigen") for f in flags
    ):
        flags.append(SINGLE_THREAD_FLAG)
    return {"XLA_FLAGS": " ".join(flags)}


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
    env = worker_environment(workers)
    log.info("local Dask cluster: %d workers, each with XLA_FLAGS=%s", workers, env["XLA_FLAGS"])
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            env=env,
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
    # a key of its own per run: the scheduler hands an existing key's result to a second
    # client, so two runs of one frame on a shared cluster would share one task
    run = uuid.uuid4().hex[:12]
    futures = [
        client.submit(
            reconstruct_frame_task,
            root,
            frame_id,
            config,
            out,
            pictures,
            key=f"vehrecon-frame-{frame_id}-{run}",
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
