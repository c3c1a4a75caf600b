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

What the user hears of, and when the campaign gives up:

- the scheduler is connected before anything is written; one that does not answer within
  :data:`CONNECT_TIMEOUT` seconds is an error naming the address and the wait;
- every lost Dask worker is reported (the scheduler's ``remove-worker`` events, through
  :meth:`bayesval.progress.Progress.warn`), with the chunks it was running;
- a cluster left without any worker for :data:`WORKER_TIMEOUT` seconds stops the campaign with a
  :class:`CampaignError` saying what is stored and how to resume;
- a campaign that fails before its first chunk is stored leaves nothing behind (the folder as it
  was); one that fails later keeps its chunks, and the error says how many and how to go on.
"""

from __future__ import annotations

import logging
import queue
import re
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from bayesval.campaign.config import Study, load_study
from bayesval.campaign.runner import check_study, run_chunk, run_nominal, sample_values
from bayesval.campaign.storage import CampaignStore, Layout, load_campaign, timeseries_indices
from bayesval.errors import BayesvalError, ParameterError
from bayesval.progress import Progress, reporting

#: seconds to wait for an existing Dask scheduler to answer (Dask's own default is 30 s)
CONNECT_TIMEOUT = 10.0
#: seconds a Dask cluster may have no worker at all before the campaign stops
WORKER_TIMEOUT = 60.0
#: seconds between two looks at the cluster while no chunk finishes
POLL_INTERVAL = 0.5
#: most samples × time steps in one chunk: a chunk's runs take about 400 bytes per sample and time step
#: (reference and three test cases), so this is about 4 GB of memory in the process that runs it
MAX_CHUNK_STEPS = 10_000_000


class CampaignError(BayesvalError, RuntimeError):
    """A campaign cannot go on (no Dask worker left, a chunk that kills its workers); the message
    says what is stored and how to resume."""


def plan(study: Study, store: CampaignStore, *, resume: bool, chunk_size: int | None,
         progress: Progress) -> tuple[Layout, bool]:
    """The campaign layout and whether it is new: the stored one on ``resume``, else a new one
    written to the manifest (replacing the manifest of a campaign that stored nothing)."""
    if store.manifest_path.exists() and store.is_empty():
        progress.warn("campaign", f"{store.out_dir} held a campaign that stored nothing; starting afresh")
        store.discard()
    if resume and store.manifest_path.exists():
        return store.open_for_resume(study, chunk_size), False
    size = int(study.spec.chunk_size if chunk_size is None else chunk_size)
    check_chunk_memory(study, size, chunk_size is not None)
    first = next(iter(study.spec.uncertain))
    values = sample_values(study, np.arange(study.n_samples), [first])[first]
    layout = Layout(study.n_samples, size, timeseries_indices(study, values))
    store.create(study, layout)
    return layout, True


def check_chunk_memory(study: Study, chunk_size: int, from_option: bool) -> None:
    """A chunk of ``chunk_size`` samples holds at most :data:`MAX_CHUNK_STEPS` samples × time steps."""
    samples = min(chunk_size, study.n_samples)
    steps = max(len(man.time_grid(study.spec.dt)) for _, man, _ in study.manoeuvre_runs)
    if samples * steps <= MAX_CHUNK_STEPS:
        return
    reason = (f"a chunk of {samples} samples × {steps:,} time steps exceeds {MAX_CHUNK_STEPS:,} sample-steps "
              f"(about {MAX_CHUNK_STEPS * 400 / 1e9:.0f} GB of memory): at most "
              f"{max(1, MAX_CHUNK_STEPS // steps)} samples per chunk with this manoeuvre and dt")
    if from_option:
        raise ParameterError("chunk_size", chunk_size, reason, "--chunk-size")
    raise study.error(("chunk_size",), chunk_size, reason + " (or --chunk-size)")


def _keep_in(layout: Layout, start: int, stop: int) -> np.ndarray:
    ts = np.asarray(layout.timeseries_samples, dtype=np.int64)
    return ts[(ts >= start) & (ts < stop)]


def _check_options(workers, scheduler, chunk_size) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ParameterError("workers", workers, "must be an integer >= 0", "--workers")
    if scheduler is not None and not str(scheduler).startswith(("tcp://", "tls://", "inproc://", "ws://")):
        raise ParameterError(
            "scheduler", scheduler, "expected an address like tcp://HOST:PORT", "--scheduler"
        )
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int)
                                   or chunk_size <= 0):
        raise ParameterError("chunk_size", chunk_size, "must be a positive integer", "--chunk-size")


def stored_summary(store: CampaignStore, layout: Layout) -> str:
    """``"k of K chunks (n of N samples) are stored in DIR"``."""
    done = store.done(layout)
    n = sum(b - a for k, (a, b) in enumerate(layout.chunks) if k in done)
    return (f"{len(done)} of {len(layout.chunks)} chunks ({n} of {layout.n_samples} samples) are stored "
            f"in {store.out_dir}")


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
    connect_timeout: float | None = None,
    worker_timeout: float | None = None,
) -> xr.Dataset:
    """Run (or, with ``resume``, finish) a study's campaign into ``out_dir`` and return
    :func:`load_campaign` of it.

    ``study`` is a :class:`Study`, a TOML path, or ``None`` for the packaged thesis study;
    ``samples`` overrides its sample count (on ``resume`` the stored count is the default);
    ``workers`` is the number of local Dask workers (``None``/``0``: no Dask, in this process),
    ``processes=False`` makes them threads; ``scheduler`` an existing Dask scheduler address instead,
    connected within ``connect_timeout`` seconds (default :data:`CONNECT_TIMEOUT`). A Dask cluster
    without any worker for ``worker_timeout`` seconds (default :data:`WORKER_TIMEOUT`) stops the
    campaign with a :class:`CampaignError`. ``on_chunk(k)`` is called after chunk ``k`` is stored.
    ``progress`` is told of stage ``"campaign"`` in samples and warned of lost workers
    (:mod:`bayesval.progress`; ``True``: bars on stderr, ``False``: silent).

    A campaign that fails before it stores its first chunk leaves ``out_dir`` as it found it; one
    that fails later keeps its chunks for ``resume``, and the error's notes say so.
    """
    _check_options(workers, scheduler, chunk_size)
    if not isinstance(study, Study):
        study = load_study(study)
    store = CampaignStore(out_dir)
    if resume and samples is None and store.manifest_path.exists():
        samples = store.read_manifest().get("n_samples")  # resume what is stored, --samples not repeated
    study = study.with_samples(samples)
    check_study(study)
    existed = store.out_dir.exists()
    with reporting(progress) as progress, _dask_client(
        workers, scheduler, processes, CONNECT_TIMEOUT if connect_timeout is None else connect_timeout
    ) as client:  # connected before anything is written
        layout, new = plan(study, store, resume=resume, chunk_size=chunk_size, progress=progress)
        done = store.done(layout)
        todo = [k for k in range(len(layout.chunks)) if k not in done]
        t0 = time.perf_counter()
        progress.start(
            "campaign", layout.n_samples, sum(b - a for k, (a, b) in enumerate(layout.chunks) if k in done)
        )

        def stored(k: int, result) -> None:
            store.write_chunk(k, result)
            a, b = layout.chunks[k]
            progress.advance("campaign", b - a)
            if on_chunk is not None:
                on_chunk(k)

        try:
            if client is None:
                if not store.has_nominal():
                    store.write_nominal(run_nominal(study))
                for k in todo:
                    a, b = layout.chunks[k]
                    stored(k, run_chunk(study, a, b, _keep_in(layout, a, b)))
            else:
                _run_on_dask(client, study, store, layout, todo, stored, retries=retries, progress=progress,
                             worker_timeout=WORKER_TIMEOUT if worker_timeout is None else worker_timeout)
        except BaseException as exc:
            if new and not store.done(layout):
                store.discard(remove_folder=not existed)
                if isinstance(exc, BayesvalError):
                    exc.add_note(f"nothing was stored: {store.out_dir} is as it was")
            elif isinstance(exc, BayesvalError) and not isinstance(exc, CampaignError):
                exc.add_note(f"{stored_summary(store, layout)}: --resume finishes them with the same study; "
                             f"with a changed study use another --out, or delete {store.out_dir}")
            raise
        progress.finish("campaign", time.perf_counter() - t0)
    return load_campaign(out_dir)


@contextmanager
def _quiet_dask_logs() -> Iterator[None]:
    """Dask's own log lines silenced but for CRITICAL, for the block: the driver says itself what a
    lost worker means, and a chunk's error arrives through its future (Dask sets levels per logger,
    so each ``distributed.*`` logger is raised)."""
    names = ["distributed", *(n for n in logging.root.manager.loggerDict if n.startswith("distributed."))]
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(max(lg.level, logging.CRITICAL))
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


@contextmanager
def _dask_client(workers: int | None, scheduler: str | None, processes: bool,
                 connect_timeout: float) -> Iterator[Any]:
    """A Dask client of a new local cluster (``workers``) or of ``scheduler``; ``None`` in process."""
    if not workers and scheduler is None:
        yield None
        return
    from distributed import Client, LocalCluster

    with _quiet_dask_logs():
        cluster = None
        if scheduler is None:
            cluster = LocalCluster(
                n_workers=workers,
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
            try:
                client = Client(scheduler, timeout=connect_timeout)
            except OSError as exc:
                why = exc.__cause__ or exc.__context__
                why = "" if why is None else re.sub(r"^in <[^>]*>: ", "", str(why)) or type(why).__name__
                raise ParameterError(
                    "scheduler", scheduler,
                    f"no Dask scheduler answered within {connect_timeout:g} s"
                    f"{f' (last attempt: {why})' if why else ''}; start one there "
                    "(`dask scheduler`) or leave out --scheduler to run in this process", "--scheduler",
                ) from None
        try:
            yield client
        finally:
            client.close(timeout=connect_timeout)
            if cluster is not None:
                cluster.close(timeout=connect_timeout)


class _Watch:
    """What the driver tells of the cluster while it waits: each lost worker (the scheduler's
    ``remove-worker`` events, topic ``"all"``) as a warning, and a :class:`CampaignError` once the
    cluster has had no worker for ``timeout`` seconds."""

    def __init__(self, client: Any, chunk_of: dict[str, int], progress: Progress, timeout: float,
                 stored: Callable[[], str]) -> None:
        self.client = client
        self.chunk_of = chunk_of  # future key -> chunk index (-1: the nominal run)
        self.progress = progress
        self.timeout = timeout
        self.stored = stored
        self.events: queue.SimpleQueue = queue.SimpleQueue()
        self.none_since: float | None = None
        client.subscribe_topic("all", self._on_event)

    def _on_event(self, event) -> None:  # runs on the client's event loop thread
        _, msg = event
        if isinstance(msg, dict) and msg.get("action") == "remove-worker" and not msg.get("expected"):
            self.events.put(msg)

    def tick(self) -> None:
        """Report the workers lost since the last call; raise if the cluster has had none for too long."""
        while True:
            try:
                msg = self.events.get_nowait()
            except queue.Empty:
                break
            running = sorted(self.chunk_of[k] for k in msg.get("processing-tasks", ()) if k in self.chunk_of)
            what = ", ".join("the nominal run" if k < 0 else f"chunk {k}" for k in running)
            self.progress.warn("campaign", f"Dask worker {msg.get('worker', '?')} was lost"
                               + (f" while running {what}; Dask runs it again" if what else ""))
        try:
            n = len(self.client.nthreads())
        except Exception:  # the scheduler itself is gone: counted as no worker
            n = 0
        now = time.monotonic()
        self.none_since = None if n else (self.none_since or now)
        if self.none_since is not None and now - self.none_since > self.timeout:
            raise CampaignError(
                f"the Dask cluster at {self.client.scheduler.address} has had no worker for "
                f"{now - self.none_since:.0f} s (the limit is {self.timeout:g} s); {self.stored()}; start "
                "workers (or leave out --scheduler) and run the same command again with --resume"
            )

    def fetch(self, fut: Any) -> Any:
        """``fut.result()``, ticking while it waits: a result lost with its worker before it was
        fetched is computed again, and may wait for a worker."""
        box: dict[str, Any] = {}
        done = threading.Event()

        def get() -> None:
            try:
                box["value"] = fut.result()
            except BaseException as exc:  # delivered to the driver below
                box["error"] = exc
            finally:
                done.set()

        threading.Thread(target=get, daemon=True, name=f"fetch {fut.key}").start()
        while not done.wait(POLL_INTERVAL):
            self.tick()
        if "error" in box:
            raise box["error"]
        return box["value"]

    def close(self) -> None:
        try:
            self.client.unsubscribe_topic("all")
        except Exception:  # the client is closing anyway
            pass


def _run_on_dask(
    client: Any,
    study: Study,
    store: CampaignStore,
    layout: Layout,
    todo: list[int],
    stored,
    *,
    retries: int,
    progress: Progress,
    worker_timeout: float,
) -> None:
    from distributed import wait
    from distributed.scheduler import KilledWorker

    tag = study.fingerprint()[:10]
    chunk_of: dict[str, int] = {}  # future key -> chunk index (-1: the nominal run)
    watch = _Watch(client, chunk_of, progress, worker_timeout, lambda: stored_summary(store, layout))
    try:
        window = 2 * max(1, len(client.nthreads())) + 1
        in_flight: set = set()
        pending = list(todo)
        if not store.has_nominal():
            fut = client.submit(run_nominal, study, key=f"bayesval-nominal-{tag}", retries=retries,
                                pure=False)
            chunk_of[fut.key] = -1
            in_flight.add(fut)

        def submit_next() -> None:
            k = pending.pop(0)
            a, b = layout.chunks[k]
            fut = client.submit(run_chunk, study, a, b, _keep_in(layout, a, b),
                                key=f"bayesval-chunk-{tag}-{k}", retries=retries, pure=False)
            chunk_of[fut.key] = k
            in_flight.add(fut)

        for _ in range(min(window, len(pending))):
            submit_next()
        while in_flight:
            try:
                finished = wait(list(in_flight), timeout=POLL_INTERVAL, return_when="FIRST_COMPLETED").done
            except TimeoutError:
                finished = set()
            watch.tick()
            for fut in finished:
                in_flight.discard(fut)
                k = chunk_of[fut.key]
                try:
                    result = watch.fetch(fut)  # re-raises the chunk's error after its retries
                except KilledWorker as exc:
                    what = "the nominal run" if k < 0 else (
                        f"chunk {k} (samples {layout.chunks[k][0]} to {layout.chunks[k][1] - 1})")
                    raise CampaignError(
                        f"{what} was running on every Dask worker that died ({exc}); a worker may run out "
                        f"of memory: try a smaller --chunk-size; {stored_summary(store, layout)}; run "
                        "the same command again with --resume"
                    ) from None
                del chunk_of[fut.key]
                fut.release()
                if k < 0:
                    store.write_nominal(result)
                else:
                    stored(k, result)
                if pending:
                    submit_next()
    finally:
        watch.close()
