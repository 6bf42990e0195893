"""``fhgraph.estimate_many``: many independent view pairs, serially or on any executor."""

from __future__ import annotations

import concurrent.futures as cf
import numbers

from ._checks import check_choice
from ._progress import draw
from .api import estimate

__all__ = ["estimate_many"]


_ERRORS = (ValueError, TypeError, NotImplementedError)
_ERROR_MODES = ("raise", "return")


def _check_job(job) -> None:
    if not isinstance(job, (tuple, list)) or len(job) != 3:
        raise TypeError(f"expected a tuple (x1, x2, labels), got {type(job).__name__}"
                        + (f" of length {len(job)}" if isinstance(job, (tuple, list)) else ""))


def _one(job, kwargs):
    x1, x2, labels = job
    return estimate(x1, x2, labels, **kwargs)


def _named(exc: Exception, n: int) -> Exception:
    """``exc`` again, its message led by the job's index (``exc`` itself if its type takes no message)."""
    try:
        named = type(exc)(f"jobs[{n}]: {exc}")
    except Exception:  # an exception type whose constructor needs other arguments
        return exc
    named.__cause__ = exc
    return named


def _chunk(first: int, jobs: list, kwargs, errors: str = "raise") -> list:
    """The results of consecutive jobs, the first being jobs[first]; an error names its job.

    errors="raise": ValueError, TypeError and NotImplementedError are raised again with the job's
    index in the message, any other exception as it is. errors="return": any exception (not
    KeyboardInterrupt and the like) takes the job's place in the list, its message naming the job.
    """
    out = []
    for n, job in enumerate(jobs, first):
        try:
            _check_job(job)
            out.append(_one(job, kwargs))
        except Exception as exc:
            if errors == "return":
                out.append(_named(exc, n))
            else:
                named = _named(exc, n) if isinstance(exc, _ERRORS) else exc
                if named is exc:
                    raise
                raise named from exc
    return out


def _auto_chunksize(total: int) -> int:
    # a task costs the executor about a millisecond (pickling, queues), a small pair a few: tasks of
    # up to 16 pairs, and at least 64 tasks while there are enough jobs, so that workers stay balanced
    return max(1, min(16, total // 64))


def estimate_many(jobs, *, method: str = "joint", sigma="auto", parameterization: str = "reduced", options=None,
                  relief=0.0, executor=None, progress: bool = True, chunksize=None, errors: str = "raise") -> list:
    """Estimate many independent pairs; results in the order of ``jobs``.

    Args:
        jobs: iterable of ``(x1, x2, labels)`` tuples, as for :func:`fhgraph.estimate`.
        method, sigma, parameterization, options, relief: as for :func:`fhgraph.estimate`, for every job.
        executor: None (run here, one after the other) or any ``concurrent.futures.Executor`` -
            a ``ProcessPoolExecutor`` locally, or a cluster's executor (e.g. a ``dask.distributed``
            client's ``get_executor()``). Jobs and results travel by pickle.
        progress: a progress bar on stderr (when it is a terminal).
        chunksize: jobs per task given to the executor (None: up to 16, so that there are at least
            64 tasks when there are that many jobs; a task's overhead, about a millisecond, is then
            small against its work). Not used without an executor.
        errors: what a job that fails does. "raise" (default): the first failure stops the batch
            (the jobs not yet started are cancelled) and is raised, its message led by
            ``jobs[n]:``. "return": every job runs; a failed job's place in the list holds its
            exception (of the type raised, e.g. :class:`fhgraph.DegenerateError`, its message led
            by ``jobs[n]:``), so ``isinstance(r, Exception)`` picks out the failures. That includes
            a job that is not a 3-tuple and, with an executor, a task that failed as a whole (e.g. a
            lost worker): each of its jobs holds that exception.

    Returns:
        list of :class:`TwoViewResult` (or, with ``errors="return"``, exceptions), one per job. The
        results are the same with and without an executor (the same code runs on the same arrays).

    Raises:
        TypeError for an executor without ``submit``, and with ``errors="raise"`` for a job that is
        not a 3-tuple (before any job runs); ValueError for a bad ``chunksize`` or ``errors``; with
        ``errors="raise"``, an error in a job is raised again with the job's index in its message.

    Example::

        out = fhgraph.estimate_many(jobs, errors="return")
        failed = {n: exc for n, exc in enumerate(out) if isinstance(exc, Exception)}
    """
    errors = check_choice(errors, "errors", _ERROR_MODES)
    if executor is not None and not (hasattr(executor, "submit") and callable(executor.submit)):
        raise TypeError(f"executor: expected a concurrent.futures.Executor (with submit) or None, "
                        f"got {type(executor).__name__}")
    if isinstance(jobs, (str, bytes)) or not hasattr(jobs, "__iter__"):
        raise TypeError(f"jobs: expected an iterable of (x1, x2, labels) tuples, got {type(jobs).__name__}")
    jobs = list(jobs)
    if chunksize is not None and (isinstance(chunksize, bool) or not isinstance(chunksize, numbers.Integral)
                                  or chunksize < 1):
        raise ValueError(f"chunksize: expected a positive integer or None, got {chunksize!r}")
    if errors == "raise":
        for n, job in enumerate(jobs):
            try:
                _check_job(job)
            except TypeError as exc:
                raise TypeError(f"jobs[{n}]: {exc}") from None
    kwargs = {"method": method, "sigma": sigma, "parameterization": parameterization, "options": options,
              "relief": relief}
    total = len(jobs)
    results = [None] * total
    if executor is None:
        for n, job in enumerate(jobs):
            results[n] = _chunk(n, [job], kwargs, errors)[0]
            draw(n + 1, total, "estimate_many", progress)
        return results
    size = int(chunksize) if chunksize is not None else _auto_chunksize(total)
    futures = {executor.submit(_chunk, n, jobs[n:n + size], kwargs, errors): n for n in range(0, total, size)}
    done = 0
    for fut in cf.as_completed(futures):
        n = futures[fut]
        try:
            part = fut.result()
        except Exception as exc:
            if errors == "raise":
                if isinstance(exc, _ERRORS):
                    for f in futures:
                        f.cancel()
                raise  # a job's error names the job
            # the task failed as a whole (in the executor, not in a job): each of its jobs holds the error
            part = [_named(exc, m) for m in range(n, min(n + size, total))]
        results[n:n + len(part)] = part
        done += len(part)
        draw(done, total, "estimate_many", progress)
    return results
