"""Mutual nearest-neighbour matching of L2-normalised local descriptors, batched on the CPU.

Similarity is the dot product; the optional Lowe ratio test compares L2 distances, which for
unit vectors follow from the similarity: d = sqrt(2 - 2 s). With ``mutual`` the ratio test is
applied in both directions (as hloc's nearest-neighbour matcher does), so matching (A, B) and
(B, A) give the same matches; ``match_pairs`` relies on this when it matches a pair from
either of its images. Exact ties (duplicate descriptors) fail the ratio test and otherwise
still give at most one match per keypoint; which of the tied ones is not specified, since the
product's rounding depends on its shape.
"""
from __future__ import annotations

from collections import OrderedDict, defaultdict
from typing import Callable, Iterable, Iterator, Mapping

import numpy as np
import torch

from ..formats.features_io import (LocalFeatures, PairMatches, build_pair_matches,
                                   canonical_unique_pairs)

# Similarity entries computed at once: 1M float32 = 4 MB, about one core's L2 cache. The
# statistics then make their passes over a block the product has just written, instead of
# over one that has gone out to L3 or memory. Stacking up to 64M entries, as before, matched
# pairs of about 1,000 128-d descriptors at 54-61 GFLOP/s; 1M entries at 84-93 (8,192
# descriptors: 55 against 91), the product alone running at 116-140; one machine, each set of
# sizes in one run (the harness's SIFT pairs: 55 -> 81-99 GFLOP/s).
BLOCK_ENTRIES = 1 << 20
# Row chunks are at least half this long. With torch's MKL (2024.2) on its AVX-512 path,
# products of 1 to 8 rows rounded differently from the whole block's, and from 16 rows on a
# chunk's entries equalled the whole block's bit for bit (60 random shapes, D = 128 to 512);
# the default's matches and scores came out byte-identical to those of 64M-entry blocks. On
# MKL's AVX2 path a product's rounding also depends on its width and on chunks of 32-64 rows
# (a reviewer's check): scores may then move by an ulp with the blocking, as the module
# docstring says of any change of shape; the matches of the tests do not.
MIN_CHUNK_ROWS = 64
NEG_INF = float("-inf")


def _as_tensor(d, what: str) -> torch.Tensor:
    t = d if isinstance(d, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(d))
    if t.ndim != 2:
        raise ValueError(f"{what}: descriptors must be a 2-D (N, D) array, got shape "
                         f"{tuple(t.shape)}")
    return torch.nn.functional.normalize(t.float(), dim=1).contiguous()


def _check_ratio(ratio):
    if ratio is not None and not 0 < ratio <= 1:
        raise ValueError(f"ratio must be in (0, 1] or None, got {ratio}")


def _passes_ratio(best: np.ndarray, second: np.ndarray, ratio: float) -> np.ndarray:
    # d1 < ratio * d2 with d^2 = 2 - 2 s, squared to avoid roots; no second neighbour (-inf)
    # always passes, an exact tie (d1 == d2) never does.
    return (1 - best) < (ratio * ratio) * (1 - second)


class _Similarity:
    """A reusable similarity buffer: a fresh allocation per block would cost page faults, and
    a reused one stays in cache."""

    def __init__(self):
        self.buffer = torch.empty(0)

    def product(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        n = a.shape[0] * b.shape[0]
        if self.buffer.numel() < n:
            self.buffer = torch.empty(n)
        out = self.buffer[:n].view(a.shape[0], b.shape[0])
        torch.matmul(a, b.T, out=out)
        return out



# The statistics below run on numpy views of the similarity block: numpy's row argmax and its
# row and column max are vectorised, while torch's topk and max-with-index over these shapes are
# 2-4x slower (benchmarked on 1024 x 1024 blocks: 0.6 ms against 1.8 ms per pair). Second-best
# values come from masking the best entries in place and taking the max again, then restoring.

def _row_stats(block: np.ndarray, need_second: bool):
    """Best value, its index (the first among ties) and the second-best value (the best again
    for a tie, -inf if there is none) of each row of a (strided) block."""
    rows = np.arange(block.shape[0])
    index = block.argmax(axis=1)
    best = block[rows, index]
    if not need_second:
        return best, index, None
    if block.shape[1] < 2:
        return best, index, np.full_like(best, NEG_INF)
    block[rows, index] = NEG_INF
    second = block.max(axis=1)
    block[rows, index] = best
    return best, index, second


def _column_stats(sim: np.ndarray, row: np.ndarray, row_best: np.ndarray,
                  row_column: np.ndarray, need_second: bool):
    """Per column of one chunk of rows: the best similarity and, if needed, the second best.

    The second best is exact for every column whose best entry is also its row's best (the
    only columns a mutual match can use); elsewhere it is the best itself, an upper bound that
    merging chunks treats correctly (the chunk's best then competes for second place).
    ``row``, ``row_best``, ``row_column``: a row of the block, its best value within one
    partner and that value's column in the whole block (one entry per row and partner).
    """
    best = sim.max(axis=0)
    if not need_second:
        return best, None
    candidate = row_best >= best[row_column]
    rows, cols = row[candidate], row_column[candidate]
    values = sim[rows, cols]
    sim[rows, cols] = NEG_INF
    second = sim.max(axis=0)
    sim[rows, cols] = values
    # Two rows tied at a column's best (both have it as their best): a tie, second = best.
    unique, counts = np.unique(cols, return_counts=True)
    tied = unique[counts > 1]
    second[tied] = best[tied]
    return best, second


def _select(row_best, row_index, row_second, col_best, col_second, ratio, min_similarity):
    """Mutual (and ratio-test) matches from row and column statistics of one pair."""
    # Row i's best column j is mutual when no row beats row i in column j.
    keep = row_best >= col_best[row_index]
    if ratio is not None:
        keep &= _passes_ratio(row_best, row_second, ratio)
        keep &= _passes_ratio(col_best[row_index], col_second[row_index], ratio)
    if min_similarity is not None:
        keep &= row_best >= min_similarity
    i0 = np.flatnonzero(keep)
    matches = np.stack([i0, row_index[keep]], axis=1).astype(np.int64)
    scores = row_best[keep].astype(np.float32)
    if len(matches) > 1:
        # Several rows tied for a column's best: keep one (the lowest index).
        _, first = np.unique(matches[:, 1], return_index=True)
        if len(first) < len(matches):
            first.sort()
            matches, scores = matches[first], scores[first]
    return matches, scores


def _match_one_block(sim: np.ndarray, sizes, offsets, ratio, min_similarity):
    """Mutual matches of every partner from one similarity block holding all rows.

    The same matches as the row-chunked path in four passes over the block instead of six:
    column best; row argmax per partner; then, for the ratio test, the mutual candidates'
    entries are masked in place and one column max and one row max (per partner, by
    ``np.maximum.reduceat``) give the second bests of exactly the rows and columns the test
    needs (a candidate's entry is the best of both its row and its column)."""
    rows = np.arange(sim.shape[0])
    col_best = sim.max(axis=0)
    found = []  # per non-empty partner: candidate rows, their columns in the block, values
    for k, n in enumerate(sizes):
        if n == 0:
            continue
        index = sim[:, offsets[k]:offsets[k] + n].argmax(axis=1) + offsets[k]
        best = sim[rows, index]
        keep = best >= col_best[index]  # no row beats this one in its best column
        if min_similarity is not None:
            keep &= best >= min_similarity
        candidates = np.flatnonzero(keep)
        columns, values = index[candidates], best[candidates]
        if len(candidates) > 1:
            # Several rows tied for a column's best: keep one (the lowest index). The others
            # stay unmasked below, so the tie makes the column's second best its best.
            _, first = np.unique(columns, return_index=True)
            if len(first) < len(candidates):
                first.sort()
                candidates, columns, values = candidates[first], columns[first], values[first]
        found.append((k, candidates, columns, values))
    if ratio is not None and found:
        all_rows = np.concatenate([c for _, c, _, _ in found])
        all_columns = np.concatenate([c for _, _, c, _ in found])
        sim[all_rows, all_columns] = NEG_INF
        col_second = sim.max(axis=0)
        starts = np.array([offsets[k] for k, _, _, _ in found])
        row_second = np.maximum.reduceat(sim, starts, axis=1)  # (rows, non-empty partners)
        sim[all_rows, all_columns] = np.concatenate([v for _, _, _, v in found])
        for j, (k, candidates, columns, values) in enumerate(found):
            # (A partner of one column leaves -inf, no second neighbour: the row test passes.)
            passes = (_passes_ratio(values, row_second[candidates, j], ratio)
                      & _passes_ratio(values, col_second[columns], ratio))
            found[j] = (k, candidates[passes], columns[passes], values[passes])
    out = [_empty() for _ in sizes]
    for k, candidates, columns, values in found:
        out[k] = (np.stack([candidates, columns - offsets[k]], axis=1).astype(np.int64),
                  values.astype(np.float32))
    return out


def _empty():
    return np.zeros((0, 2), np.int64), np.zeros(0, np.float32)


def row_chunks(rows: int, cols: int) -> list[tuple[int, int]]:
    """(start, stop) of the row chunks of a (rows, cols) similarity block: equal parts of at
    most BLOCK_ENTRIES entries, except that no chunk is shorter than MIN_CHUNK_ROWS / 2 rows
    (see there): a block wider than BLOCK_ENTRIES / MIN_CHUNK_ROWS columns takes chunks of
    up to MIN_CHUNK_ROWS rows."""
    per_chunk = max(MIN_CHUNK_ROWS, BLOCK_ENTRIES // max(1, cols))
    count = max(1, -(-rows // per_chunk))
    bounds = [rows * i // count for i in range(count + 1)]
    return list(zip(bounds[:-1], bounds[1:]))


def stack_partners(rows: int, partner_sizes: Iterable[int], batch_size: int) -> Iterator[int]:
    """How many partners each product stacks, in order: up to ``batch_size`` partners while
    ``rows`` x their keypoints stays within BLOCK_ENTRIES, and always at least one (a pair
    larger than that is computed in row chunks). ``partner_sizes`` is read lazily, one past
    the batch it closes, so that partners are loaded as they are needed."""
    taken = cols = 0
    for n in partner_sizes:
        if taken and (taken == batch_size or (cols + n) * max(1, rows) > BLOCK_ENTRIES):
            yield taken
            taken = cols = 0
        taken += 1
        cols += n
    if taken:
        yield taken


def _match_block(d0: torch.Tensor, partners: list[torch.Tensor], ratio, min_similarity,
                 scratch: _Similarity, mutual: bool = True):
    """Matches of d0 with each partner, from one product of d0 with the stacked partners.

    Rows of d0 are taken in the chunks of ``row_chunks``; column statistics are merged
    across chunks. Returns a list of (matches, scores).
    """
    sizes = [len(d) for d in partners]
    if len(d0) == 0 or sum(sizes) == 0:
        return [_empty() for _ in partners]
    dims = {d.shape[1] for d in partners if len(d)} | {d0.shape[1]}
    if len(dims) > 1:
        raise ValueError(f"descriptor dimensions differ: {sorted(dims)}")
    stacked = torch.cat([d for d in partners if len(d)]) if len(partners) > 1 else partners[0]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    need_second = ratio is not None
    chunks = row_chunks(len(d0), len(stacked))
    if mutual and len(chunks) == 1:
        return _match_one_block(scratch.product(d0, stacked).numpy(), sizes, offsets, ratio,
                                min_similarity)
    rows = [[] for _ in partners]  # per partner: (best, index, second) of each row chunk
    col_best = col_second = None
    for start, stop in chunks:
        sim = scratch.product(d0[start:stop], stacked).numpy()
        chunk_best, chunk_column = [], []
        for k, n in enumerate(sizes):
            if n:
                stats = _row_stats(sim[:, offsets[k]:offsets[k] + n], need_second)
                rows[k].append(stats)
                chunk_best.append(stats[0])
                chunk_column.append(stats[1] + offsets[k])
        if not mutual:
            continue
        # Column statistics (partner -> d0) are per column: one pass over the whole block.
        row_ids = np.tile(np.arange(sim.shape[0]), len(chunk_best))
        best, second = _column_stats(sim, row_ids, np.concatenate(chunk_best),
                                     np.concatenate(chunk_column), need_second)
        if col_best is None:
            col_best, col_second = best, second
        else:
            if need_second:
                # Second best of the union; equal bests (a tie) make it the best, as wanted.
                col_second = np.maximum(np.minimum(col_best, best),
                                        np.maximum(col_second, second))
            col_best = np.maximum(col_best, best)
    out = []
    for k, n in enumerate(sizes):
        if n == 0:
            out.append(_empty())
            continue
        row_best, row_index, row_second = (
            np.concatenate(parts) if parts[0] is not None else None for parts in zip(*rows[k]))
        if not mutual:
            keep = np.ones(len(row_best), bool)
            if need_second:
                keep &= _passes_ratio(row_best, row_second, ratio)
            if min_similarity is not None:
                keep &= row_best >= min_similarity
            i0 = np.flatnonzero(keep)
            out.append((np.stack([i0, row_index[keep]], axis=1).astype(np.int64),
                        row_best[keep].astype(np.float32)))
            continue
        cols = slice(offsets[k], offsets[k] + n)
        out.append(_select(row_best, row_index, row_second, col_best[cols],
                           None if col_second is None else col_second[cols], ratio,
                           min_similarity))
    return out


def match_descriptors(d0, d1, ratio: float | None = None, mutual: bool = True,
                      min_similarity: float | None = None):
    """Nearest-neighbour matches of descriptors d0 (N0, D) to d1 (N1, D).

    Returns (matches (M, 2) int64 indices into d0 and d1, scores (M,) float32 similarities),
    ordered by the index into d0. With ``mutual`` a match must be the nearest neighbour in
    both directions; ``ratio`` is Lowe's test on L2 distances (in both directions when
    mutual). Rows are L2-normalised here, so raw descriptors are accepted.
    """
    _check_ratio(ratio)
    t0, t1 = _as_tensor(d0, "d0"), _as_tensor(d1, "d1")
    with torch.inference_mode():
        return _match_block(t0, [t1], ratio, min_similarity, _Similarity(), mutual=mutual)[0]


def assign_pairs(pairs: list[tuple[str, str]]) -> dict[str, list[tuple[int, str]]]:
    """Give each pair (by index) to one of its two images, so that few images own many pairs.

    Greedy: the image with the most unassigned pairs takes them all, repeat. An owner is
    multiplied once against all its partners, so fewer owners mean larger, faster products
    and fewer descriptor loads.
    """
    by_image: dict[str, set[int]] = defaultdict(set)
    for p, (a, b) in enumerate(pairs):
        by_image[a].add(p)
        by_image[b].add(p)
    owned: dict[str, list[tuple[int, str]]] = {}
    remaining = {n: s for n, s in by_image.items()}
    while remaining:
        # Ties broken by name so that the grouping (and float rounding) is reproducible.
        owner = max(remaining, key=lambda n: (len(remaining[n]), n))
        taken = sorted(remaining.pop(owner))
        owned[owner] = []
        for p in taken:
            a, b = pairs[p]
            partner = b if a == owner else a
            owned[owner].append((p, partner))
            if partner in remaining:
                remaining[partner].discard(p)
                if not remaining[partner]:
                    del remaining[partner]
    return owned


class _DescriptorCache:
    """Normalised float32 descriptors of recently used images (LRU, bounded in bytes)."""

    def __init__(self, features, max_bytes: int = 1 << 30):
        self.features = features
        self.max_bytes = max_bytes
        self.bytes = 0
        self.items: OrderedDict[str, torch.Tensor] = OrderedDict()

    def __getitem__(self, name: str) -> torch.Tensor:
        if name in self.items:
            self.items.move_to_end(name)
            return self.items[name]
        t = _as_tensor(self.features[name].descriptors, f"descriptors of image {name!r}")
        self.items[name] = t
        self.bytes += t.numel() * 4
        while self.bytes > self.max_bytes and len(self.items) > 1:
            _, old = self.items.popitem(last=False)
            self.bytes -= old.numel() * 4
        return t


def match_pairs(features: Mapping[str, LocalFeatures], pairs, ratio: float | None = None,
                batch_size: int = 1, threads: int = 1,
                progress: Callable[[int, int], None] | None = None,
                min_similarity: float | None = None) -> PairMatches:
    """Mutual-NN matches of every pair, as PairMatches (matches in (name0, name1) order).

    ``features``: a LocalFeatureReader (or any mapping name -> LocalFeatures). Pairs are made
    canonical (name0 < name1) and deduplicated; the result lists them in first-seen order and
    equals ``match_descriptors(d[name0], d[name1], ratio)`` on each. Each owner image is
    multiplied against up to ``batch_size`` partner images stacked into one matrix, as many
    as fit a cache-sized block (``stack_partners``): fewer, larger products for small
    images, and a block still in cache for the statistics. ``progress(done, total)`` is
    called as pairs complete.
    """
    _check_ratio(ratio)
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) \
            or batch_size < 1:
        raise ValueError(f"match_pairs: batch_size must be a positive integer, got {batch_size!r}")
    pairs = canonical_unique_pairs(pairs)
    results: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(pairs)
    cache = _DescriptorCache(features)
    scratch = _Similarity()
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(max(1, int(threads)))
    done = 0
    try:
        with torch.inference_mode():
            for owner, partners in assign_pairs(pairs).items():
                d_owner = cache[owner]
                sizes = (len(cache[partner]) for _, partner in partners)
                start = 0
                for count in stack_partners(len(d_owner), sizes, batch_size):
                    batch = partners[start:start + count]
                    start += count
                    _match_batch(d_owner, owner, batch, cache, pairs, results, ratio,
                                 min_similarity, scratch)
                    done += len(batch)
                    if progress is not None:
                        progress(done, len(pairs))
    finally:
        torch.set_num_threads(previous_threads)
    return build_pair_matches(pairs, [r[0] for r in results], [r[1] for r in results])


def _match_batch(d_owner, owner, batch, cache, pairs, results, ratio, min_similarity, scratch):
    partner_desc = [cache[partner] for _, partner in batch]
    try:
        per_pair = _match_block(d_owner, partner_desc, ratio, min_similarity, scratch)
    except ValueError as error:
        raise ValueError(f"image {owner!r} and its partners {[p for _, p in batch]}: "
                         f"{error}") from error
    for (p, _), (m, s) in zip(batch, per_pair):
        if pairs[p][0] != owner:
            # The owner is the pair's second image: swap columns, order by name0's index.
            m = m[:, ::-1]
            order = np.argsort(m[:, 0], kind="stable")
            m, s = np.ascontiguousarray(m[order]), s[order]
        results[p] = (m, s)
