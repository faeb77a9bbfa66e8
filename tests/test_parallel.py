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
