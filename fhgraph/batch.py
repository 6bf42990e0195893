"""``fhgraph.estimate_many``: many independent view pairs, serially or on any executor."""

from __future__ import annotations

import concurrent.futures as cf

from ._progress import draw

__all__ = ["estimate_many"]


def _one(job, kwargs):
    from ._estimate import estimate

    x1, x2, labels = job
    return estimate(x1, x2, labels, **kwargs)


def estimate_many(jobs, *, method: str = "joint", sigma=1.0, parameterization: str = "reduced", options=None,
                  executor=None, progress: bool = True) -> list:
    """Estimate many independent pairs; results in the order of ``jobs``.

    Args:
        jobs: iterable of ``(x1, x2, labels)`` tuples, as for :func:`fhgraph.estimate`.
        method, sigma, parameterization, options: as for :func:`fhgraph.estimate`, for every job.
        executor: None (run here, one after the other) or any ``concurrent.futures.Executor`` -
            a ``ProcessPoolExecutor`` locally, or a cluster's executor (e.g. a ``dask.distributed``
            client's ``get_executor()``). Jobs and results travel by pickle.
        progress: a progress bar on stderr (when it is a terminal).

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
    for n, job in enumerate(jobs):
        if not isinstance(job, (tuple, list)) or len(job) != 3:
            raise TypeError(f"jobs[{n}]: expected a tuple (x1, x2, labels), got {type(job).__name__}"
                            + (f" of length {len(job)}" if isinstance(job, (tuple, list)) else ""))
    kwargs = {"method": method, "sigma": sigma, "parameterization": parameterization, "options": options}
    total = len(jobs)
    results = [None] * total
    if executor is None:
        for n, job in enumerate(jobs):
            try:
                results[n] = _one(job, kwargs)
            except (ValueError, TypeError, NotImplementedError) as exc:
                raise type(exc)(f"jobs[{n}]: {exc}") from exc
            draw(n + 1, total, "estimate_many", progress)
        return results
    futures = {executor.submit(_one, job, kwargs): n for n, job in enumerate(jobs)}
    done = 0
    for fut in cf.as_completed(futures):
        n = futures[fut]
        try:
            results[n] = fut.result()
        except (ValueError, TypeError, NotImplementedError) as exc:
            for f in futures:
                f.cancel()
            raise type(exc)(f"jobs[{n}]: {exc}") from exc
        done += 1
        draw(done, total, "estimate_many", progress)
    return results
