"""Running a campaign: chunks of samples as Dask tasks, streamed to storage, progress reported by stage.

Execution backends (thesis §4.2 Monte Carlo sampling, parallelised):

- default (``workers=None`` or ``0``): in this process, one chunk after the other, no Dask. The
  models' numba kernels already run in parallel over the samples of a chunk on every core, so on a
  small machine this is the fastest (see ``bench/bench_campaign.py``);
- ``workers=N`` (N ≥ 1): a local Dask cluster on loopback with N worker processes (numba limited to
  one thread each), or N threads with ``processes=False``;
- ``scheduler="tcp://HOST:PORT"``: an existing Dask cluster.

The driver keeps at most a few chunks in flight, writes each finished chunk atomically
(:mod:`.storage`) and drops it, so memory does not grow with the sample count. A failing chunk is
retried (``retries``); a worker lost mid-campaign has its chunks rescheduled by Dask. Results are
identical for any chunk size and worker count (:mod:`.sampling`).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import xarray as xr

from bayesval.campaign.config import Study, load_study
from bayesval.campaign.runner import check_study, run_chunk, run_nominal
from bayesval.campaign.sampling import draw_samples
from bayesval.campaign.storage import CampaignStore, Layout, load_campaign, timeseries_indices
from bayesval.errors import ParameterError
from bayesval.progress import Progress, reporting


def plan(study: Study, store: CampaignStore, *, resume: bool, chunk_size: int | None) -> Layout:
    """The campaign layout: the stored one on ``resume``, else a new one written to the manifest."""
    if resume and store.manifest_path.exists():
        return store.open_for_resume(study, chunk_size)
    size = int(study.spec.chunk_size if chunk_size is None else chunk_size)
    first = next(iter(study.spec.uncertain))
    values = draw_samples({first: study.spec.uncertain[first]}, np.arange(study.n_samples), study.spec.seed)[
        first
    ]
    layout = Layout(study.n_samples, size, timeseries_indices(study, values))
    store.create(study, layout)
    return layout


def _keep_in(layout: Layout, start: int, stop: int) -> np.ndarray:
    ts = np.asarray(layout.timeseries_samples, dtype=np.int64)
    return ts[(ts >= start) & (ts < stop)]


def run_campaign(
    study: Study | str | Path | None,
    out_dir: str | Path,
    *,
    samples: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: Progress | bool | None = True,
    chunk_size: int | None = None,
    processes: bool = True,
    retries: int = 2,
    on_chunk: Callable[[int], None] | None = None,
) -> xr.Dataset:
    """Run (or, with ``resume``, finish) a study's campaign into ``out_dir`` and return
    :func:`load_campaign` of it.

    ``study`` is a :class:`Study`, a TOML path, or ``None`` for the packaged thesis study;
    ``samples`` overrides its sample count; ``workers`` is the number of local Dask workers
    (``None``/``0``: no Dask, in this process), ``processes=False`` makes them threads; ``scheduler``
    an existing Dask scheduler address instead. ``on_chunk(k)`` is called after chunk ``k`` is stored.
    ``progress`` is told of stage ``"campaign"`` in samples (:mod:`bayesval.progress`; ``True``: bars
    on stderr, ``False``: silent).
    """
    if not isinstance(study, Study):
        study = load_study(study)
    store = CampaignStore(out_dir)
    if resume and samples is None and store.manifest_path.exists():
        samples = store.read_manifest().get("n_samples")  # resume what is stored, --samples not repeated
    study = study.with_samples(samples)
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise ParameterError("workers", workers, "must be an integer >= 0", "--workers")
    if scheduler is not None and not str(scheduler).startswith(("tcp://", "tls://", "inproc://", "ws://")):
        raise ParameterError(
            "scheduler", scheduler, "expected an address like tcp://HOST:PORT", "--scheduler"
        )
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int)
                                   or chunk_size <= 0):
        raise ParameterError("chunk_size", chunk_size, "must be a positive integer", "--chunk-size")
    check_study(study)
    layout = plan(study, store, resume=resume, chunk_size=chunk_size)
    done = store.done(layout)
    todo = [k for k in range(len(layout.chunks)) if k not in done]
    t0 = time.perf_counter()
    with reporting(progress) as progress:
        progress.start(
            "campaign", layout.n_samples, sum(b - a for k, (a, b) in enumerate(layout.chunks) if k in done)
        )

        def stored(k: int, result) -> None:
            store.write_chunk(k, result)
            a, b = layout.chunks[k]
            progress.advance("campaign", b - a)
            if on_chunk is not None:
                on_chunk(k)

        if not workers and scheduler is None:
            if not store.has_nominal():
                store.write_nominal(run_nominal(study))
            for k in todo:
                a, b = layout.chunks[k]
                stored(k, run_chunk(study, a, b, _keep_in(layout, a, b)))
        else:
            _run_on_dask(
                study,
                store,
                layout,
                todo,
                stored,
                workers=workers,
                scheduler=scheduler,
                processes=processes,
                retries=retries,
            )
        progress.finish("campaign", time.perf_counter() - t0)
    return load_campaign(out_dir)


def _run_on_dask(
    study: Study,
    store: CampaignStore,
    layout: Layout,
    todo: list[int],
    stored,
    *,
    workers: int | None,
    scheduler: str | None,
    processes: bool,
    retries: int,
) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=processes,
            host="127.0.0.1",
            protocol="tcp://",
            dashboard_address=None,
            silence_logs=logging.ERROR,
            # one compute thread per worker process: the models' numba kernels would otherwise each
            # start a thread per core and oversubscribe the machine
            **({"env": {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}} if processes else {}),
        )
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        n_workers = max(1, len(client.scheduler_info(n_workers=-1).get("workers", {})) or (workers or 1))
        window = 2 * n_workers + 1
        tag = study.fingerprint()[:10]
        futures = as_completed()
        index: dict[str, int] = {}  # future key -> chunk index (-1: the nominal run)
        pending = list(todo)
        if not store.has_nominal():
            fut = client.submit(
                run_nominal, study, key=f"bayesval-nominal-{tag}", retries=retries, pure=False
            )
            index[fut.key] = -1
            futures.add(fut)

        def submit_next() -> None:
            k = pending.pop(0)
            a, b = layout.chunks[k]
            fut = client.submit(
                run_chunk,
                study,
                a,
                b,
                _keep_in(layout, a, b),
                key=f"bayesval-chunk-{tag}-{k}",
                retries=retries,
                pure=False,
            )
            index[fut.key] = k
            futures.add(fut)

        for _ in range(min(window, len(pending))):
            submit_next()
        for fut in futures:
            result = fut.result()  # re-raises the chunk's error after its retries
            k = index.pop(fut.key)
            fut.release()
            if k < 0:
                store.write_nominal(result)
            else:
                stored(k, result)
            if pending:
                submit_next()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
