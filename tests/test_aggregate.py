"""Aggregates that the order of their values cannot change (the order of points in a model or of
images in a reconstruction is not a property of the data)."""
import numpy as np

from locbench.infra.aggregate import exact_mean, exact_sum, row_sums
from locbench.retrieval.precision_recall import precision_recall_at_k


def test_sums_and_means_are_the_same_bits_in_any_order():
    rng = np.random.default_rng(0)
    values = rng.lognormal(0.0, 3.0, 10_000)  # many magnitudes: float sums depend on order
    orders = [rng.permutation(len(values)) for _ in range(5)]
    assert len({np.sum(values[o]) for o in orders}) > 1  # what numpy gives
    assert len({exact_sum(values[o]) for o in orders}) == 1
    assert len({exact_mean(values[o]) for o in orders}) == 1
    assert np.isnan(exact_mean([]))
    rows = np.stack([values[o][:999] for o in orders[:1]] * 3)
    shuffled = np.stack([rng.permutation(row) for row in rows])
    np.testing.assert_array_equal(row_sums(rows), row_sums(shuffled))


def test_precision_at_k_does_not_depend_on_the_query_order():
    rng = np.random.default_rng(1)
    relevant = rng.random((301, 40)) < 0.3
    indices = np.stack([rng.permutation(40) for _ in range(301)])
    order = rng.permutation(301)
    a = precision_recall_at_k(indices, relevant, [1, 3, 7])
    b = precision_recall_at_k(indices[order], relevant[order], [1, 3, 7])
    assert a == b
