"""Running a campaign: encounters on a local process pool (the default) or a Dask cluster, streamed to
``DIR/encounters.jsonl`` as they finish, resumable after a crash or Ctrl-C.

``encounters.jsonl`` holds one JSON object per line: a header first (``{"campaign": name, "digest": ...}``, the
campaign's :meth:`~uavcosim.campaign.spec.Campaign.digest` and the record version), then one record per finished
encounter (:mod:`uavcosim.campaign.fly`), in the order they finished. Each line goes out with a single ``write`` on
a file opened for appending, then ``fsync``: a crash leaves at most one torn last line, which a rerun removes before
it appends. A rerun with the same campaign skips every encounter already recorded (failed ones included: they are
deterministic); another campaign's directory is refused.

The results do not depend on the executor or the number of workers: every record is a pure function of (campaign,
k) apart from its ``timing``, and the aggregate is computed from the records sorted by k.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavcosim import stop
from uavcosim.campaign.fly import RECORD_VERSION, fly_encounter
from uavcosim.campaign.spec import Campaign
from uavcosim.errors import CampaignError, UsageError

__all__ = ["run_campaign", "read_records", "RunStats", "JSONL"]

JSONL = "encounters.jsonl"
MAX_WORKERS_PER_CPU = 4
"""The most local worker processes per usable CPU (more only thrash: an encounter is CPU-bound)."""
MAX_ATTEMPTS = 2
"""An encounter whose worker process dies is tried this many times before it is recorded as failed."""


@dataclass
class RunStats:
    """How a campaign run went (wall-clock facts, not results)."""

    executor: str
    workers: int
    done_before: int = 0          # records found in encounters.jsonl (resumed)
    flown: int = 0                # encounters flown by this run
    wall_s: float = 0.0
    worker_restarts: int = 0
    per_min: float | None = None  # encounters flown per minute by this run
    extra: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- the record file


def _header(c: Campaign) -> dict[str, Any]:
    return {"campaign": c.campaign.name, "digest": c.digest(), "record_version": RECORD_VERSION}


def read_records(path: str | Path, c: Campaign | None = None, *, repair: bool = False) -> list[dict[str, Any]]:
    """The records of an ``encounters.jsonl``, in file order (the header left out).

    Args:
        path: the file.
        c: when given, the file must belong to this campaign (same digest and record version).
        repair: truncate a torn last line (a run killed while writing it) instead of ignoring it.

    Returns:
        The records; a torn last line is left out.

    Raises:
        CampaignError: the file belongs to another campaign, or a line other than the last is not JSON.
    """
    path = Path(path)
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1          # a line without its newline was torn by a crash while being written
    records: list[dict[str, Any]] = []
    header = None
    for i, raw in enumerate(data[:end].split(b"\n")[:-1]):
        if not raw.strip():
            continue
        try:
            obj = json.loads(raw)
        except json.JSONDecodeError:
            raise CampaignError(f"{path}: line {i + 1} is not JSON: the file is damaged") from None
        if header is None:
            header = obj
            if c is not None and (obj.get("digest") != c.digest() or obj.get("record_version") != RECORD_VERSION):
                raise CampaignError(f"{path} holds the results of another campaign ({obj.get('campaign')!r}, digest "
                                    f"{str(obj.get('digest'))[:12]}, record version {obj.get('record_version')}); "
                                    f"give another --out, or remove the file to start again")
            continue
        records.append(obj)
    if repair and end < len(data):
        with path.open("r+b") as fh:
            fh.truncate(end)
    return records


class _Appender:
    """Appends one JSON line per call: a single ``write`` on an ``O_APPEND`` descriptor, then ``fsync``."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def append(self, obj: dict[str, Any]) -> None:
        line = (json.dumps(obj, sort_keys=True, allow_nan=False) + "\n").encode()
        n = os.write(self.fd, line)
        while n < len(line):   # a short write (a signal, a full disk): finish the line or fail loudly
            n += os.write(self.fd, line[n:])
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)


# --------------------------------------------------------------------------- progress


class _Bar:
    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.enabled = total, done, enabled
        self.t0, self.flown = time.perf_counter(), 0

    def tick(self) -> None:
        self.done += 1
        self.flown += 1
        if not self.enabled:
            return
        dt = time.perf_counter() - self.t0
        rate = self.flown / dt * 60.0 if dt > 0 else 0.0
        left = (self.total - self.done) / (self.flown / dt) if self.flown and dt > 0 else float("nan")
        eta = f"{int(left // 60)}:{int(left % 60):02d} left" if left == left else "--:-- left"
        sys.stderr.write(f"\rcampaign: {self.done}/{self.total} encounters, {rate:.1f}/min, {eta}   ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


# --------------------------------------------------------------------------- executors


def _worker_init() -> None:
    """A pool worker: Ctrl-C is the parent's to handle (it stops the pool), not each worker's."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _in_process(c: Campaign, todo: list[int], stats: RunStats) -> Iterator[dict[str, Any]]:
    for k in todo:
        yield fly_encounter(c, k)


def _pool(c: Campaign, todo: list[int], stats: RunStats) -> Iterator[dict[str, Any]]:
    """A local process pool (spawned processes: each builds its own plants); at most 2 x workers in flight, so
    that memory stays bounded whatever n. A worker that dies (a crash in a plant's C++ code, the OOM killer) breaks
    the pool: the pool is rebuilt and its encounters are tried again, up to :data:`MAX_ATTEMPTS` times."""
    ctx = multiprocessing.get_context("spawn")
    queue = list(reversed(todo))
    attempts: dict[int, int] = {}
    while queue:
        pool = cf.ProcessPoolExecutor(max_workers=stats.workers, mp_context=ctx, initializer=_worker_init)
        running: dict[cf.Future, int] = {}
        broken = False
        try:
            while queue or running:
                while queue and len(running) < 2 * stats.workers and not broken:
                    k = queue.pop()
                    attempts[k] = attempts.get(k, 0) + 1
                    running[pool.submit(fly_encounter, c, k)] = k
                done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    k = running.pop(fut)
                    try:
                        yield fut.result()
                    except cf.process.BrokenProcessPool:
                        broken = True
                        if attempts[k] >= MAX_ATTEMPTS:
                            yield {"v": RECORD_VERSION, "k": k, "status": "error", "geometry": None, "on": None,
                                   "off": None, "timing": {},
                                   "reason": f"its worker process died {attempts[k]} times (a crash or the "
                                             f"out-of-memory killer)"}
                        else:
                            queue.append(k)
                if broken and not running:
                    stats.worker_restarts += 1
                    break
        finally:
            _stop_pool(pool)


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Stop a pool now: pending work is cancelled and the worker processes are ended (an interrupted campaign
    must not wait for the encounters in flight; they are flown again on resume)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=10)


def _reachable(address: str) -> None:
    """A ``tcp://host:port`` scheduler that refuses connections is a usage error at once (the Dask client would
    retry until its timeout)."""
    import socket
    from urllib.parse import urlsplit

    u = urlsplit(address if "://" in address else f"tcp://{address}")
    if u.scheme != "tcp" or u.hostname is None:
        return   # tls://, inproc:// ...: left to the client
    try:
        port = u.port or 8786
    except ValueError:
        raise UsageError(f"--dask {address}: not a scheduler address (tcp://host:port)") from None
    try:
        socket.create_connection((u.hostname, port), timeout=5.0).close()
    except OSError as e:
        raise UsageError(f"--dask {address}: cannot connect to the scheduler: {e.strerror or e}") from None


def _dask(address: str) -> Callable[[Campaign, list[int], RunStats], Iterator[dict[str, Any]]]:
    def run(c: Campaign, todo: list[int], stats: RunStats) -> Iterator[dict[str, Any]]:
        try:
            from dask.distributed import Client, as_completed
        except ImportError:
            raise UsageError("--dask needs dask.distributed: pip install 'uavcosim[cluster]'") from None
        _reachable(address)
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise UsageError(f"--dask {address}: cannot connect to the scheduler: {e}") from None
        try:
            stats.workers = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
            stats.extra["dask_scheduler"] = address
            [cfut] = client.scatter([c], broadcast=True)
            window = 4 * stats.workers
            queue = list(reversed(todo))
            digest = c.digest()[:10]

            def submit(k: int) -> Any:
                return client.submit(fly_encounter, cfut, k, key=f"uavcosim-{digest}-{k}", pure=False,
                                     retries=MAX_ATTEMPTS - 1)

            ac = as_completed([submit(queue.pop()) for _ in range(min(window, len(queue)))])
            for fut in ac:
                try:
                    rec = fut.result()
                except Exception as e:   # a worker lost more often than the retries allow
                    k = int(str(fut.key).rsplit("-", 1)[1])
                    rec = {"v": RECORD_VERSION, "k": k, "status": "error", "geometry": None, "on": None,
                           "off": None, "timing": {}, "reason": f"dask: {type(e).__name__}: {e}"[:2000]}
                if queue:
                    ac.add(submit(queue.pop()))
                yield rec
        finally:
            client.close()
    return run


# --------------------------------------------------------------------------- the campaign


def run_campaign(c: Campaign, out: str | Path, *, workers: int | None = None, dask: str | None = None,
                 progress: bool | None = None, only: list[int] | None = None,
                 pool: bool = False) -> tuple[list[dict[str, Any]], RunStats]:
    """Fly every encounter of ``c`` not yet recorded in ``out/encounters.jsonl``, appending each record as it
    finishes.

    Args:
        c: the campaign.
        out: the output directory (created).
        workers: processes of the local pool (default: the CPUs this process may use); 1 flies in this process.
        dask: a Dask scheduler address (``tcp://host:8786``) to run on instead of the local pool.
        progress: show a progress bar on stderr (default: when stderr is a terminal).
        only: fly only these indices (each < ``c.campaign.n``), for a partial rerun.
        pool: use a process pool even for one worker (the benchmark compares 1 and 2 processes alike).

    Returns:
        ``(records, stats)``: every record of the campaign in ``encounters.jsonl`` (sorted by k), and how the run
        went.

    Raises:
        CampaignError: ``out`` holds another campaign's records.
        UsageError: a bad worker count, a bad index, or an unreachable Dask scheduler.
        KeyboardInterrupt: interrupted; every finished encounter is in the file, the rest is flown on rerun.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    n = c.campaign.n
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if workers is not None and not 1 <= workers <= max(MAX_WORKERS_PER_CPU * cpus, 8):
        raise UsageError(f"--workers must be in 1..{max(MAX_WORKERS_PER_CPU * cpus, 8)} ({MAX_WORKERS_PER_CPU} per "
                         f"usable CPU: each worker is a process with its own planner and plant), got {workers}")
    if only is not None:
        bad = [k for k in only if not 0 <= k < n]
        if bad:
            raise UsageError(f"encounter indices must be in 0..{n - 1}, got {bad[:5]}")
    if dask is not None:
        _reachable(dask)   # before anything is written: bad input writes nothing
    out.mkdir(parents=True, exist_ok=True)
    path = out / JSONL
    done: set[int] = set()
    if path.exists():
        done = {r["k"] for r in read_records(path, c, repair=True)}
    if not path.exists() or not path.stat().st_size:   # new, or only a torn header was written
        path.write_text(json.dumps(_header(c), sort_keys=True) + "\n", encoding="utf-8")
    wanted = sorted(set(only)) if only is not None else list(range(n))
    todo = [k for k in wanted if k not in done]
    if dask is not None:
        stats = RunStats("dask", 0)
        execute = _dask(dask)
    else:
        w = workers or cpus
        w = min(w, max(1, len(todo)))
        in_process = w == 1 and not pool
        stats = RunStats("in-process" if in_process else "process-pool", w)
        execute = _in_process if in_process else _pool
    stats.done_before = len(done & set(wanted))
    bar = _Bar(len(wanted), stats.done_before, sys.stderr.isatty() if progress is None else progress)
    t0 = time.perf_counter()
    app = _Appender(path)
    results = execute(c, todo, stats) if todo else iter(())
    try:
        for rec in results:
            app.append(rec)
            stats.flown += 1
            bar.tick()
            stop.check()   # a Ctrl-C Python swallowed: stop here, with this record kept
    finally:
        if hasattr(results, "close"):
            results.close()   # an interrupted executor stops its pool or its Dask client now
        app.close()
        bar.close()
        stats.wall_s = time.perf_counter() - t0
        stats.per_min = stats.flown / stats.wall_s * 60.0 if stats.flown and stats.wall_s > 0 else None
    recs = {r["k"]: r for r in read_records(path, c)}
    return [recs[k] for k in sorted(recs) if k < n], stats
