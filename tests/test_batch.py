import concurrent.futures as cf
import re

import numpy as np
import pytest

import fhgraph
from fhgraph import batch
from fhgraph.simulate import simulate


def jobs(n):
    out = []
    for t in range(n):
        sc = simulate(1 + t % 3, sigma=1.0, rng=t)
        out.append((sc.x1, sc.x2, sc.labels))
    return out


def test_results_in_order_and_identical_with_a_process_pool():
    js = jobs(6)
    serial = fhgraph.estimate_many(js, progress=False)
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        pooled = fhgraph.estimate_many(js, executor=ex, progress=False)
    for (x1, x2, labels), a, b in zip(js, serial, pooled):
        one = fhgraph.estimate(x1, x2, labels)
        np.testing.assert_allclose(a.F, one.F, atol=1e-12)
        np.testing.assert_allclose(b.F, a.F, atol=1e-12)
        for k in a.H:
            np.testing.assert_allclose(b.H[k], a.H[k], atol=1e-12)
        np.testing.assert_allclose(b.covariance_F(), a.covariance_F(), rtol=1e-9, atol=1e-16)


def test_thread_pool_and_options_pass_through():
    # one LM iteration stops every job short of convergence, which the defaults reach in several:
    # the results must be those of fhgraph.estimate with the same options, not with the defaults
    js = jobs(3)
    opts = {"max_iterations": 1}
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        rs = fhgraph.estimate_many(js, method="separate", options=opts, executor=ex, progress=False)
    for (x1, x2, labels), r in zip(js, rs):
        assert r.method == "separate"
        limited = fhgraph.estimate(x1, x2, labels, method="separate", options=opts)
        default = fhgraph.estimate(x1, x2, labels, method="separate")
        assert default.status is fhgraph.Status.CONVERGED and default.iterations > 1
        assert r.status is fhgraph.Status.MAX_ITERATIONS
        assert r.iterations == limited.iterations == 1
        np.testing.assert_array_equal(r.F, limited.F)
        assert r.cost_history == limited.cost_history
        assert not np.allclose(r.F, default.F, rtol=0, atol=1e-12)


def test_bad_jobs_and_executor():
    with pytest.raises(TypeError, match="executor: expected a concurrent.futures.Executor"):
        fhgraph.estimate_many(jobs(1), executor=object())
    with pytest.raises(TypeError, match=r"jobs\[0\]: expected a tuple \(x1, x2, labels\)"):
        fhgraph.estimate_many([np.zeros((3, 2))])
    x1, x2, labels = jobs(1)[0]
    with pytest.raises(ValueError, match=r"jobs\[1\]: labels: expected shape"):
        fhgraph.estimate_many([(x1, x2, labels), (x1, x2, labels[:-1])], progress=False)


@pytest.mark.parametrize("chunksize", [None, 1, 2, 4, 100])
def test_chunks_give_the_same_results_in_order(chunksize):
    js = jobs(7)
    serial = fhgraph.estimate_many(js, progress=False)
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        pooled = fhgraph.estimate_many(js, executor=ex, progress=False, chunksize=chunksize)
    assert len(pooled) == len(js)
    for a, b in zip(serial, pooled):
        np.testing.assert_array_equal(b.F, a.F)
        assert sorted(b.H) == sorted(a.H)


def test_an_error_inside_a_chunk_names_its_job_and_bad_chunksize():
    x1, x2, labels = jobs(1)[0]
    js = [(x1, x2, labels)] * 4 + [(x1, x2, labels[:-1])]
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        with pytest.raises(ValueError, match=r"^jobs\[4\]: labels: expected shape"):
            fhgraph.estimate_many(js, executor=ex, progress=False, chunksize=3)
    for bad in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="chunksize: expected a positive integer"):
            fhgraph.estimate_many(js, progress=False, chunksize=bad)


def check_returned(js, out, bad):
    """out[n] is an exception for n in bad (dict n -> (type, message regex)), else the job's result."""
    assert len(out) == len(js)
    for n, (job, r) in enumerate(zip(js, out)):
        if n in bad:
            kind, message = bad[n]
            assert type(r) is kind and re.match(message, str(r)), (n, r)
        else:
            assert isinstance(r, fhgraph.TwoViewResult), (n, r)
            np.testing.assert_allclose(r.F, fhgraph.estimate(*job).F, atol=1e-12)


def mixed_jobs():
    js = jobs(5)
    x1, x2, labels = js[1]
    js[1] = (x1, x2, labels[:-1])  # labels of the wrong length
    sc = simulate(1, off_plane_points=0, rng=3)
    js[3] = (sc.x1, sc.x2, sc.labels)  # all points on one plane: F is not determined
    return js


BAD = {1: (ValueError, r"^jobs\[1\]: labels: expected shape"),
       3: (fhgraph.DegenerateError, r"^jobs\[3\]: all points but 0 lie on plane 0")}


def test_errors_return_gives_failed_jobs_as_exceptions_in_place():
    js = mixed_jobs()
    with pytest.raises(ValueError, match=r"^jobs\[1\]: labels"):
        fhgraph.estimate_many(js, progress=False)  # errors="raise" is the default
    check_returned(js, fhgraph.estimate_many(js, progress=False, errors="return"), BAD)


@pytest.mark.parametrize("chunksize", [1, 2, 10])
def test_errors_return_with_a_thread_pool(chunksize):
    js = mixed_jobs()
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        out = fhgraph.estimate_many(js, executor=ex, progress=False, chunksize=chunksize, errors="return")
    check_returned(js, out, BAD)


def test_errors_return_with_a_process_pool():
    js = mixed_jobs()
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        out = fhgraph.estimate_many(js, executor=ex, progress=False, chunksize=2, errors="return")
    check_returned(js, out, BAD)


def test_errors_return_covers_malformed_jobs_and_other_exceptions(monkeypatch):
    js = jobs(3)
    js[0] = np.zeros((3, 2))
    with pytest.raises(TypeError, match=r"^jobs\[0\]: expected a tuple \(x1, x2, labels\), got ndarray"):
        fhgraph.estimate_many(js, progress=False)
    out = fhgraph.estimate_many(js, progress=False, errors="return")
    check_returned(js, out, {0: (TypeError, r"^jobs\[0\]: expected a tuple \(x1, x2, labels\), got ndarray$")})

    real = batch._one

    def flaky(job, kwargs):
        if len(job[0]) == len(js[2][0]):
            raise RuntimeError("solver blew up")
        return real(job, kwargs)

    monkeypatch.setattr(batch, "_one", flaky)
    with pytest.raises(RuntimeError, match="^solver blew up$"):  # raised as it is
        fhgraph.estimate_many(js[1:], progress=False)
    out = fhgraph.estimate_many(js[1:], progress=False, errors="return")
    check_returned(js[1:], out, {1: (RuntimeError, r"^jobs\[1\]: solver blew up$")})


class LostExecutor:
    """An executor whose every task fails as a whole (a worker lost, an unpicklable job...)."""

    def submit(self, fn, *args):
        f = cf.Future()
        f.set_exception(RuntimeError("worker lost"))
        return f


def test_errors_return_with_tasks_that_fail_in_the_executor():
    js = jobs(3)
    with pytest.raises(RuntimeError, match="worker lost"):
        fhgraph.estimate_many(js, executor=LostExecutor(), progress=False, chunksize=2)
    out = fhgraph.estimate_many(js, executor=LostExecutor(), progress=False, chunksize=2, errors="return")
    assert [type(r) for r in out] == [RuntimeError] * 3
    assert [str(r) for r in out] == ["jobs[0]: worker lost", "jobs[1]: worker lost", "jobs[2]: worker lost"]


def test_errors_argument_is_checked():
    for bad in ("ignore", None, True):
        with pytest.raises(ValueError, match=r"errors: expected one of 'raise', 'return', got "):
            fhgraph.estimate_many(jobs(1), progress=False, errors=bad)


def test_relief_passes_through_and_changes_the_estimates():
    from fhgraph.simulate import simulate

    scs = [simulate(2, sigma=0.5, points_per_plane=40, relief=1.5, rng=s) for s in range(3)]
    jobs = [(sc.x1, sc.x2, sc.labels) for sc in scs]
    many = fhgraph.estimate_many(jobs, relief="estimate", progress=False)
    for (x1, x2, lab), r in zip(jobs, many):
        one = fhgraph.estimate(x1, x2, lab, relief="estimate")
        assert r.relief == one.relief and any(t > 0 for t in r.relief.values())
        np.testing.assert_array_equal(r.F, one.F)
    plain = fhgraph.estimate_many(jobs, progress=False)
    assert all(all(t == 0 for t in r.relief.values()) for r in plain)
