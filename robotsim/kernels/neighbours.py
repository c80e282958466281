"""Neighbour search: the Verlet list's cell-grid build, radius queries over its candidates, clearances."""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit


@njit
def _first_at_least(ordered, value):  # pragma: no cover - compiled
    """First index of the ascending (K,) `ordered` whose value is >= value (binary search)."""
    low, high = 0, ordered.shape[0]
    while low < high:
        middle = (low + high) // 2
        if ordered[middle] < value:
            low = middle + 1
        else:
            high = middle
    return low


@njit
def _cell_sweep(positions, limit, cell_x, cell_y, rows, columns, order, sorted_key, fill, sender, counting):
    # pragma: no cover - compiled
    """One pass of pairs_by_grid over each robot's 3 x 3 cells: counts or fills neighbours.

    pairs_by_grid's pass over each robot's 3 x 3 cells: counting, fill[i] += 1 per neighbour of i;
    else sender[fill[i]] = j, fill[i] += 1. Each robot's count is kept in a register (an increment through
    memory waits for its own store every neighbour), and every candidate is written, the neighbours
    advancing the count, without a branch on a comparison that comes out either way (sender must have a
    spare row at its end for the last robot's last write)."""
    for i in range(positions.shape[0]):
        xi, yi = positions[i, 0], positions[i, 1]
        low_y, high_y = max(cell_y[i] - 1, 0), min(cell_y[i] + 1, rows - 1)
        found = fill[i]
        for column in range(max(cell_x[i] - 1, 0), min(cell_x[i] + 1, columns - 1) + 1):
            first = _first_at_least(sorted_key, column * rows + low_y)
            last = _first_at_least(sorted_key, column * rows + high_y + 1)
            for t in range(first, last):
                j = order[np.uint64(t)]  # unsigned indices: no negative-index fix-up
                uj = np.uint64(j)
                dx = positions[uj, 0] - xi
                dy = positions[uj, 1] - yi
                if not counting:
                    sender[np.uint64(found)] = j
                found += (j != i) & (dx * dx + dy * dy <= limit)
        fill[i] = found


@njit
def _order_by_key(key, largest):  # pragma: no cover - compiled
    """(n,) int64 order that sorts the (n,) non-negative int64 `key` (all <= largest) ascending, stably.

    A least-significant-digit radix sort, 8 bits a pass and only as many passes as `largest` needs (two for
    up to 65,536 cells): each pass a counting sort. Written out rather than np.argsort, whose compiled sort
    costs the first run seconds of compiling."""
    n = key.shape[0]
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[i] = i
    scratch = np.empty(n, dtype=np.int64)
    count = np.empty(257, dtype=np.int64)
    shift = 0
    while shift == 0 or largest >> shift > 0:
        count[:] = 0
        for i in range(n):
            count[((key[order[i]] >> shift) & 255) + 1] += 1
        for digit in range(256):
            count[digit + 1] += count[digit]
        for i in range(n):
            digit = (key[order[i]] >> shift) & 255
            scratch[count[digit]] = order[i]
            count[digit] += 1
        order, scratch = scratch, order
        shift += 8
    return order


SCAN_LIMIT = 64  # robots up to which pairs_within_radius tests every pair instead of building a cell grid


def pairs_within_radius(positions, radius):
    """Directed (K,) int32 receiver and sender of every pair within `radius` (m), sorted by receiver, sender.

    The same arrays by either algorithm: pairs_by_scan for up to SCAN_LIMIT robots (N^2 / 2 tests, no grid
    to build, and a kernel that compiles in a tenth of the grid's time, so a small world's first run does not
    compile the grid at all), pairs_by_grid above."""
    if positions.shape[0] <= SCAN_LIMIT:
        return pairs_by_scan(positions, radius)
    return pairs_by_grid(positions, radius)


@njit
def pairs_by_scan(positions, radius):  # pragma: no cover - compiled
    """pairs_within_radius by testing every pair (i, j), i and j in ascending order: for few robots.

    Two passes over the same test: the first counts the pairs, the second (arrays of that size made) fills
    them in."""
    n = positions.shape[0]
    limit = radius * radius
    receiver = np.empty(0, dtype=np.int32)
    sender = np.empty(0, dtype=np.int32)
    for filling in range(2):  # 0: count, 1: fill
        k = 0
        for i in range(n):
            xi, yi = positions[i, 0], positions[i, 1]
            for j in range(n):
                dx = positions[j, 0] - xi
                dy = positions[j, 1] - yi
                if j != i and dx * dx + dy * dy <= limit:
                    if filling:
                        receiver[k] = i
                        sender[k] = j
                    k += 1
        if not filling:
            receiver = np.empty(k, dtype=np.int32)
            sender = np.empty(k, dtype=np.int32)
    return receiver, sender


@njit
def pairs_by_grid(positions, radius):  # pragma: no cover - compiled
    """pairs_within_radius from a uniform cell grid: for many robots.

    Every pair of robots at most `radius` (m) apart, both ways, as directed index arrays receiver (K,)
    and sender (K,) sorted by receiver, then sender: the Verlet list's build, from a uniform cell grid.
    The two are int32 (robot numbers fit; the list is kept for tens of steps, 8 bytes a pair instead of 16).

    Cells of side `radius` (or wider, so that the cell numbers of a far-flung group still fit in an int64:
    a wider cell is as exact, only slower) over the robots' bounding box; robots sorted by cell, so each
    robot's 3 x 3 block of cells is three runs of the sorted order (_order_by_key), found by binary search.
    A pair is kept when dx dx + dy dy <= radius^2. Positions must be finite."""
    n = positions.shape[0]
    limit = radius * radius
    xmin = ymin = math.inf
    xmax = ymax = -math.inf
    for i in range(n):
        xmin = min(xmin, positions[i, 0])
        xmax = max(xmax, positions[i, 0])
        ymin = min(ymin, positions[i, 1])
        ymax = max(ymax, positions[i, 1])
    side_x = max(radius, (xmax - xmin) / 2.0 ** 24)
    side_y = max(radius, (ymax - ymin) / 2.0 ** 24)
    columns = int((xmax - xmin) / side_x) + 1 if n else 1
    rows = int((ymax - ymin) / side_y) + 1 if n else 1
    cell_x = np.empty(n, dtype=np.int64)
    cell_y = np.empty(n, dtype=np.int64)
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        cell_x[i] = min(int((positions[i, 0] - xmin) / side_x), columns - 1)
        cell_y[i] = min(int((positions[i, 1] - ymin) / side_y), rows - 1)
        key[i] = cell_x[i] * rows + cell_y[i]
    order = _order_by_key(key, columns * rows - 1)
    sorted_key = key[order]
    count = np.zeros(n + 1, dtype=np.int64)
    unused = np.empty(0, dtype=np.int32)  # the counting pass writes no sender (the same types as the next)
    _cell_sweep(positions, limit, cell_x, cell_y, rows, columns, order, sorted_key, count[1:], unused, True)
    for i in range(n):  # count each robot's neighbours, then fill them in
        count[i + 1] += count[i]
    sender = np.empty(count[n] + 1, dtype=np.int32)  # one spare row: every candidate is written
    _cell_sweep(positions, limit, cell_x, cell_y, rows, columns, order, sorted_key, count[:n].copy(), sender,
                False)
    sender = sender[:count[n]]
    receiver = np.empty(count[n], dtype=np.int32)
    most = 0
    for i in range(n):
        most = max(most, count[i + 1] - count[i])
    ordered = np.empty(most, dtype=np.int32)
    for i in range(n):  # the few neighbours of robot i sorted: each one's place counted without branches
        a, b = count[i], count[i + 1]  # (the robots are distinct, so the places are too; an insertion sort
        for t in range(a, b):  # mispredicted a branch per neighbour, which come in no order of number)
            j = sender[np.uint64(t)]
            place = 0
            for u in range(a, b):
                place += sender[np.uint64(u)] < j
            ordered[np.uint64(place)] = j
            receiver[np.uint64(t)] = i
        for t in range(a, b):
            sender[np.uint64(t)] = ordered[np.uint64(t - a)]
    return receiver, sender


@njit
def radius_queries(positions, receiver, sender, limits, once):  # pragma: no cover - compiled
    """R radius queries over the (C,) candidate pairs: row starts, directed pairs, unordered (K, 2) pairs.

    Every neighbour query of a step in one call over the Verlet list's candidate pairs.

    receiver, sender (C,) are the candidates (sorted by receiver, then sender); limits (R,) squared radii;
    once (R,) bool. For query k the candidates with |p_sender - p_receiver|^2 <= limits[k] are kept, in
    the candidates' order: directed pairs (receiver, sender) in rows start[k]:start[k + 1] of the two
    row outputs, and where once[k], the same pairs with receiver < sender as (K, 2) unordered pairs in rows
    pair_start[k]:pair_start[k + 1] of the last. The squared distances are a difference, then dx dx +
    dy dy. No offsets are written: whoever needs a row's world offset takes it
    from the positions, the same difference (the measurement kernels as they turn it into the receiver's
    frame, NeighbourSearch.neighbours for everyone else), which saves 16 B a row of stores here and of
    loads there.

    The queries are taken widest first: the widest computes each candidate's squared distance from the
    positions, and each narrower one filters the answer of the smallest wider one taken so far, so that
    its comparisons run over what the wider one kept. The filters write every row and advance by the
    comparison's outcome instead of branching on it: about half the candidates pass, and a mispredicted
    branch per candidate cost more than the rest of the work (measured: 193 against 60-odd us for the
    safety range's 22,000 candidates in the packed case). Memory traffic is the rest of the cost (48,600
    candidates in, 60,000 rows out, packed at N = 1000), so no per-candidate array is kept beyond the
    kept candidates' numbers and squared distances. The kept candidates'
    numbers are int32 (fewer than 2^31 candidates: 16 GB of them), and every gather and store indexes
    with unsigned integers (numba's fix-up of negative indices is a few instructions each)."""
    count = receiver.shape[0]
    if count >= 2 ** 31:  # the kept candidates' numbers are int32 (half the traffic of int64)
        raise ValueError("radius_queries: 2^31 candidate pairs or more")
    queries = limits.shape[0]
    widest_first = np.empty(queries, dtype=np.int64)  # widest first, equal radii in their order (stable)
    for k in range(queries):
        place = 0
        for other in range(queries):
            place += (limits[other] > limits[k]) | ((limits[other] == limits[k]) & (other < k))
        widest_first[place] = k
    # the candidate numbers each query keeps, query k's in rows kept_start[k]:kept_start[k] + kept_count[k]
    # of one buffer (each query's rows a spare one longer: every candidate is written)
    kept = np.empty(queries * (count + 1), dtype=np.int32)
    kept_start = np.empty(queries, dtype=np.int64)
    kept_count = np.zeros(queries, dtype=np.int64)
    source_d2 = np.empty(count + 1)
    chosen_d2 = np.empty(count + 1)
    source_start = source_count = 0
    for q in range(queries):
        k = widest_first[q]
        limit = limits[k]
        first = q * (count + 1)
        kept_start[k] = first
        # every candidate is written, the kept ones advance the row: no branch to mispredict on a coin-flip
        # comparison; each query keeps its squared distances beside its candidates for the next one
        row = 0
        if q == 0:  # the widest: the geometry of every candidate, from the positions
            for c in range(count):
                # unsigned indices (here and below): no negative-index fix-up at each gather and store
                i, j = np.uint64(receiver[c]), np.uint64(sender[c])
                dx = positions[j, 0] - positions[i, 0]
                dy = positions[j, 1] - positions[i, 1]
                d2 = dx * dx + dy * dy
                kept[np.uint64(first + row)] = c
                chosen_d2[np.uint64(row)] = d2
                row += d2 <= limit
        else:
            for c in range(source_count):
                d2 = source_d2[c]
                kept[np.uint64(first + row)] = kept[np.uint64(source_start + c)]
                chosen_d2[np.uint64(row)] = d2
                row += d2 <= limit
        kept_count[k] = row
        source_start, source_count = first, row
        source_d2, chosen_d2 = chosen_d2, source_d2
    start = np.zeros(queries + 1, dtype=np.int64)
    pair_start = np.zeros(queries + 1, dtype=np.int64)
    for k in range(queries):
        start[k + 1] = start[k] + kept_count[k]
        one_way = 0
        if once[k]:
            for c in range(kept_start[k], kept_start[k] + kept_count[k]):
                index = np.uint64(kept[c])
                one_way += receiver[index] < sender[index]
        pair_start[k + 1] = pair_start[k] + one_way
    out_receiver = np.empty(start[queries], dtype=np.int64)
    out_sender = np.empty(start[queries], dtype=np.int64)
    out_pairs = np.empty((pair_start[queries] + 1, 2), dtype=np.int64)  # one spare row, as above
    for k in range(queries):
        first = kept_start[k]
        row = start[k]
        pair_row = pair_start[k]
        pairs_too = once[k]
        for c in range(kept_count[k]):
            index = np.uint64(kept[np.uint64(first + c)])
            i, j = receiver[index], sender[index]
            out = np.uint64(row + c)
            out_receiver[out] = i
            out_sender[out] = j
            if pairs_too:
                out_pairs[np.uint64(pair_row), 0] = i
                out_pairs[np.uint64(pair_row), 1] = j
                pair_row += i < j
    return start, out_receiver, out_sender, pair_start, out_pairs[:pair_start[queries]]


@njit
def radius_queries_bounded(positions, receiver, sender, limits, once, bounds):  # pragma: no cover - compiled
    """radius_queries with its (R + 1,) row starts written into bounds (2 R + 2,): three arrays back.

    radius_queries with its two row-start arrays written into bounds (2 R + 2,) int64 (start, then
    pair_start) instead of returned: three arrays come back to Python, not five (each returned array is
    boxed, about 0.5 us at small N)."""
    start, out_receiver, out_sender, pair_start, out_pairs = radius_queries(positions, receiver, sender, limits,
                                                                            once)
    queries = limits.shape[0]
    for k in range(queries + 1):
        bounds[k] = start[k]
        bounds[queries + 1 + k] = pair_start[k]
    return out_receiver, out_sender, out_pairs


@njit
def largest_move_squared(positions, anchor):  # pragma: no cover - compiled
    """max over robots of |positions - anchor|^2 (m^2) for (N, 2) arrays; -inf for none, nan if any nan.

    A nan anywhere gives nan: a robot thrown out of the world forces the Verlet list's rebuild."""
    largest = -math.inf
    for i in range(positions.shape[0]):
        dx = positions[i, 0] - anchor[i, 0]
        dy = positions[i, 1] - anchor[i, 1]
        square = dx * dx + dy * dy
        if not square <= largest:
            if square != square:
                return math.nan
            largest = square
    return largest


@njit
def smallest_clearance(positions, radii, pairs):  # pragma: no cover - compiled
    """min over (K, 2) pairs of centre distance minus both radii (m); inf for no pairs.

    min over pairs (a, b) of |c_a - c_b| - r_a - r_b (m); inf for no pairs."""
    best = math.inf
    for k in range(pairs.shape[0]):
        a, b = pairs[k, 0], pairs[k, 1]
        dx = positions[a, 0] - positions[b, 0]
        dy = positions[a, 1] - positions[b, 1]
        gap = math.sqrt(dx * dx + dy * dy) - radii[a] - radii[b]
        best = min(best, gap)
    return best


@njit
def smallest_clearance_within(candidate_positions, positions, radii, receiver, sender, limit):
    # pragma: no cover - compiled
    """(any candidate pair within sqrt(limit) m, their smallest gap (m)) over the directed candidates.

    (any pair within, smallest gap): the clearance accounting's nearest gap when no pair is within contact
    reach, in one pass over the Verlet list's directed candidates (receiver, sender). The pairs are those
    with receiver < sender and |c_sender - c_receiver|^2 <= limit at `candidate_positions` (the search's, as
    radius_queries keeps them: the same difference, then dx dx + dy dy), in the candidates' order; the gap of
    each is smallest_clearance's at `positions` (now), so the result is smallest_clearance over
    radius_queries' unordered pairs of that radius, bit for bit, without the query's arrays."""
    best = math.inf
    found = False
    for c in range(receiver.shape[0]):
        i, j = receiver[c], sender[c]
        if i >= j:
            continue
        dx = candidate_positions[j, 0] - candidate_positions[i, 0]
        dy = candidate_positions[j, 1] - candidate_positions[i, 1]
        if not dx * dx + dy * dy <= limit:
            continue
        found = True
        gx = positions[i, 0] - positions[j, 0]
        gy = positions[i, 1] - positions[j, 1]
        gap = math.sqrt(gx * gx + gy * gy) - radii[i] - radii[j]
        best = min(best, gap)
    return found, best


@njit
def nearest_centre_gap(positions, radii):  # pragma: no cover - compiled
    """min over robots of the gap (m) to the robot with the nearest centre, all pairs; inf for < 2 robots.

    min over robots i of |c_i - c_j| - r_i - r_j (m) with j the robot whose centre is nearest i's, over
    all pairs (for a few robots, where a KD-tree costs more than the pairs); inf for fewer than two."""
    n = positions.shape[0]
    best = math.inf
    for i in range(n):
        nearest = math.inf
        other = -1
        for j in range(n):
            if j == i:
                continue
            dx = positions[j, 0] - positions[i, 0]
            dy = positions[j, 1] - positions[i, 1]
            distance = math.sqrt(dx * dx + dy * dy)
            if distance < nearest:
                nearest = distance
                other = j
        if other >= 0:
            best = min(best, nearest - radii[i] - radii[other])
    return best
