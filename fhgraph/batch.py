"""``fhgraph.estimate_many``: many independent view pairs, serially or on any executor."""

from __future__ import annotations

import concurrent.futures as cf
import numbers

from ._progress import draw
from .api import estimate

__all__ = ["estimate_many"]


_ERRORS = (ValueError, TypeError, NotImplementedError)


def _one(job, kwargs):
    x1, x2, labels = job
    return estimate(x1, x2, labels, **kwargs)


def _chunk(first: int, jobs: list, kwargs) -> list:
    """The results of consecutive jobs, the first being jobs[first]; an error names its job."""
    out = []
    for n, job in enumerate(jobs, first):
        try:
            out.append(_one(job, kwargs))
        except _ERRORS as exc:
            raise type(exc)(f"jobs[{n}]: {exc}") from exc
    return out


def _auto_chunksize(total: int) -> int:
    # a task costs the executor about a millisecond (pickling, queues), a small pair a few: tasks of
    # up to 16 pairs, and at least 64 tasks while there are enough jobs, so that workers stay balanced
    return max(1, min(16, total // 64))


def estimate_many(jobs, *, method: str = "joint", sigma=1.0, parameterization: str = "reduced", options=None,
                  executor=None, progress: bool = True, chunksize=None) -> list:
    """Estimate many independent pairs; results in the order of ``jobs``.

    Args:
        jobs: iterable of ``(x1, x2, labels)`` tuples, as for :func:`fhgraph.estimate`.
        method, sigma, parameterization, options: as for :func:`fhgraph.estimate`, for every job.
        executor: None (run here, one after the other) or any ``concurrent.futures.Executor`` -
            a ``ProcessPoolExecutor`` locally, or a cluster's executor (e.g. a ``dask.distributed``
            client's ``get_executor()``). Jobs and results travel by pickle.
        progress: a progress bar on stderr (when it is a terminal).
        chunksize: jobs per task given to the executor (None: up to 16, so that there are at least
            64 tasks when there are that many jobs; a task's overhead, about a millisecond, is then
            small against its work). Not used without an executor.

    Returns:
        list of :class:`TwoViewResult`, one per job. The results are the same with and without an
        executor (the same code runs on the same arrays).

    Raises:
        TypeError for a job that is not a 3-tuple or an executor without ``submit``; an error in a
        job is raised again with the job's index in its message.
    """
    if executor is not None and not (hasattr(executor, "submit") and callable(executor.submit)):
        raise TypeError(f"executor: expected a concurrent.futures.Executor (with submit) or None, "
                        f"got {type(executor).__name__}")
    if isinstance(jobs, (str, bytes)) or not hasattr(jobs, "__iter__"):
        raise TypeError(f"jobs: expected an iterable of (x1, x2, labels) tuples, got {type(jobs).__name__}")
    jobs = list(jobs)
    if chunksize is not None and (isinstance(chunksize, bool) or not isinstance(chunksize, numbers.Integral)
                                  or chunksize < 1):
        raise ValueError(f"chunksize: expected a positive integer or None, got {chunksize!r}")
    for n, job in enumerate(jobs):
        if not isinstance(job, (tuple, list)) or len(job) != 3:
            raise TypeError(f"jobs[{n}]: expected a tuple (x1, x2, labels), got {type(job).__name__}"
                            + (f" of length {len(job)}" if isinstance(job, (tuple, list)) else ""))
    kwargs = {"method": method, "sigma": sigma, "parameterization": parameterization, "options": options}
    total = len(jobs)
    results = [None] * total
    if executor is None:
        for n, job in enumerate(jobs):
            results[n] = _chunk(n, [job], kwargs)[0]
            draw(n + 1, total, "estimate_many", progress)
        return results
    size = int(chunksize) if chunksize is not None else _auto_chunksize(total)
    futures = {executor.submit(_chunk, n, jobs[n:n + size], kwargs): n for n in range(0, total, size)}
    done = 0
    for fut in cf.as_completed(futures):
        n = futures[fut]
        try:
            part = fut.result()
        except _ERRORS:
            for f in futures:
                f.cancel()
            raise  # its message names the job
        results[n:n + len(part)] = part
        done += len(part)
        draw(done, total, "estimate_many", progress)
    return results
