"""The parallel engines give the serial results, in order."""
import numpy as np
import pytest

from fusion.parallel import check_scheduler, parallel_map


def _power(shared, x):
    return shared ** x


def _square(x):
    return x * x


def _boom(x):
    if x == 3:
        raise ValueError(f"item {x} is bad")
    return x


def test_check_scheduler():
    assert check_scheduler(None) is None
    assert check_scheduler("local") == "local:2" and check_scheduler("local:3") == "local:3"
    assert check_scheduler(" tcp://10.0.0.5:8786 ") == "tcp://10.0.0.5:8786"
    for bad in ("local:0", "local:x", "", "tcp://a b"):
        with pytest.raises(ValueError, match="scheduler"):
            check_scheduler(bad)


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_parallel_map_keeps_the_order_and_the_values(n_jobs):
    items = list(range(12))
    assert parallel_map(_square, items, n_jobs=n_jobs) == [x * x for x in items]
    assert parallel_map(_power, items, shared=2, n_jobs=n_jobs) == [2 ** x for x in items]
    got = {}
    out = parallel_map(_square, items, n_jobs=n_jobs, consume=lambda i, r: got.__setitem__(i, r))
    assert out == [None] * 12 and got == {x: x * x for x in items}
    with pytest.raises(ValueError, match="item 3 is bad"):
        parallel_map(_boom, items, n_jobs=n_jobs)


def test_parallel_map_on_a_local_dask_cluster():
    pytest.importorskip("distributed")
    items = list(range(7))
    arr = np.arange(5.0)
    np.testing.assert_array_equal(np.array(parallel_map(_power, items, shared=arr, scheduler="local:2")),
                                  np.array(parallel_map(_power, items, shared=arr)))
    with pytest.raises(ValueError, match="item 3 is bad"):
        parallel_map(_boom, items, scheduler="local:2")


def test_fit_routes_trains_each_route_on_worker_processes(tiny_campaign, tmp_path):
    # two "routes" (two subsets of the tiny campaign's drives) and one whose export is
    # missing: joblib's two processes save the same models as this process does, and the
    # broken route is reported while the others are kept
    import json

    from fusion import RoutePositioner
    from fusion.fleet import RouteJob, fit_routes

    c = tiny_campaign
    ex = [str(c.root / d.export) for d in c.split("train") + c.split("val")]
    jobs = [RouteJob("a", tuple(ex[:3])), RouteJob("b", tuple(ex[3:]), n_segments=5),
            RouteJob("broken", (str(tmp_path / "missing.zip"),))]
    par = fit_routes(jobs, tmp_path / "par", n_jobs=2)
    ser = fit_routes(jobs[:2], tmp_path / "ser", n_jobs=1)
    assert set(par) == {"a", "b", "failures"} and list(par["failures"]) == ["broken"]
    assert "missing.zip" in par["failures"]["broken"]
    X = RoutePositioner.load(par["a"]).windows(c.recording(c.split("test")[0])).windows[:20]
    for name in ("a", "b"):
        p, s = RoutePositioner.load(par[name]), RoutePositioner.load(ser[name])
        assert p.config.n_segments == (5 if name == "b" else s.config.n_segments)
        np.testing.assert_array_equal(p.class_prior_, s.class_prior_)
        np.testing.assert_array_equal(p.segment_proba(X), s.segment_proba(X))
        # the route as saved (the loaded one is rebuilt from rounded coordinates)
        assert json.loads((par[name] / "positioner.json").read_text())["route_length_m"] == \
            json.loads((ser[name] / "positioner.json").read_text())["route_length_m"]
    with pytest.raises(FileExistsError, match="already exist"):
        fit_routes(jobs[:1], tmp_path / "par")
    with pytest.raises(ValueError, match="distinct"):
        fit_routes([jobs[0], jobs[0]], tmp_path / "x")
