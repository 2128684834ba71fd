"""Numba search kernels of the road-travel oracle (service/travel.py): bounded Dijkstra on the hub graph, one
search per distinct source hub (in parallel), and the exact local correction on the full lane graph.

Every kernel takes CSR arrays (indptr (H+1,), indices (E,), weights (E,) [m]) and node/hub index arrays
(int64) and fills a caller's output array [m] in place; np.inf marks pairs beyond the bound or unreachable.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def heap_pop(key, val, size):
    """Remove the root of a binary min-heap held in key (float) / val (int) arrays of `size` entries.

    Returns (root key, root value, new size): the last entry moves to the root and sifts down."""
    d, u = key[0], val[0]
    size -= 1
    if size > 0:
        k, kk, kv = 0, key[size], val[size]
        while True:
            c = 2 * k + 1
            if c >= size:
                break
            if c + 1 < size and key[c + 1] < key[c]:
                c += 1
            if key[c] >= kk:
                break
            key[k], val[k] = key[c], val[c]
            k = c
        key[k], val[k] = kk, kv
    return d, u, size


@njit(cache=True, inline="always")
def heap_push(key, val, size, d, v):
    """Add (d, v) to the heap (capacity permitting: the caller checks) and sift it up; returns the new size."""
    k = size
    while k > 0:
        p = (k - 1) // 2
        if key[p] <= d:
            break
        key[k], val[k] = key[p], val[p]
        k = p
    key[k], val[k] = d, v
    return size + 1


@njit(cache=True)
def _bounded_dijkstra(indptr, indices, weights, source, limit, is_target, n_targets):
    """(H,) shortest distances [m] from source on a CSR graph, np.inf beyond limit [m] or unreachable.

    The search stops once all n_targets nodes flagged in is_target (H,) bool are settled (other entries are then
    upper bounds, not needed by the caller).

    Binary heap on arrays with lazy deletion (a node may sit in the heap more than once; stale entries are
    skipped), about twice as fast as heapq on tuples.
    """
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    done = np.zeros(n, np.bool_)
    cap = max(16, 2 * n)
    key = np.empty(cap)
    val = np.empty(cap, np.int64)
    size = 1
    key[0], val[0] = 0.0, source
    dist[source] = 0.0
    while size > 0:
        d, u, size = heap_pop(key, val, size)
        if done[u]:
            continue
        done[u] = True
        if is_target[u]:
            n_targets -= 1
            if n_targets == 0:
                break
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = d + weights[e]
            if nd < dist[v] and nd <= limit:
                dist[v] = nd
                if size == cap:  # grow (rare: lazy entries beyond 2n)
                    key = np.concatenate((key, np.empty(cap)))
                    val = np.concatenate((val, np.empty(cap, np.int64)))
                    cap *= 2
                size = heap_push(key, val, size, nd, v)
    return dist


@njit(cache=True, inline="always")
def _write_rows(out, sources, hub_dist, src_limit, src_node, src_tail, src_chain, src_pos, dst_node, dst_hub,
                dst_head, dst_chain, dst_pos):
    """out[s, :] for the sources sharing one hub search, inf beyond each source's limit src_limit[s] [m]."""
    for s in sources:
        lim = src_limit[s]
        for d in range(dst_node.shape[0]):
            value = _leg(s, d, hub_dist, src_node, src_tail, src_chain, src_pos, dst_node, dst_hub, dst_head,
                         dst_chain, dst_pos)
            out[s, d] = value if value <= lim else np.inf


@njit(cache=True, inline="always")
def _leg(s, d, hub_dist, src_node, src_tail, src_chain, src_pos, dst_node, dst_hub, dst_head, dst_chain, dst_pos):
    """Source s to destination d [m] through the hubs (hub_dist: distances from s's hub), or straight along a
    chain both lie on, or 0 on the same node."""
    value = src_tail[s] + hub_dist[dst_hub[d]] + dst_head[d]
    if src_chain[s] >= 0 and src_chain[s] == dst_chain[d] and dst_pos[d] >= src_pos[s]:
        value = min(value, dst_pos[d] - src_pos[s])  # straight along the shared chain
    if src_node[s] == dst_node[d]:
        value = 0.0
    return value


@njit(cache=True, parallel=True)
def many_to_many(indptr, indices, weights, hubs, group_ptr, group_src, src_node, src_tail, src_chain, src_pos,
                  dst_node, dst_hub, dst_head, dst_chain, dst_pos, limit, out):
    """Fill out (S, D) [m]: one search per distinct source hub hubs[g], written to its sources' rows
    group_src[group_ptr[g]:group_ptr[g + 1]]."""
    is_target = np.zeros(indptr.shape[0] - 1, np.bool_)
    is_target[dst_hub] = True
    n_targets = int(is_target.sum())
    src_limit = np.full(out.shape[0], limit)
    for g in prange(hubs.shape[0]):
        dist = _bounded_dijkstra(indptr, indices, weights, hubs[g], limit, is_target, n_targets)
        _write_rows(out, group_src[group_ptr[g]:group_ptr[g + 1]], dist, src_limit, src_node, src_tail, src_chain,
                    src_pos, dst_node, dst_hub, dst_head, dst_chain, dst_pos)


@njit(cache=True, parallel=True)
def pair_searches(indptr, indices, weights, hubs, group_ptr, pair_of, src_node, src_tail, src_chain, src_pos,
                   dst_node, dst_hub, dst_head, dst_chain, dst_pos, limit, width, n_buckets, out):
    """out[p] [m] for pairs p = pair_of[group_ptr[g]:group_ptr[g + 1]] leaving source hub hubs[g]: one search per
    hub, stopped as soon as that group's target hubs are settled (cheap for short legs). width > 0: bucket-queue
    searches (_search_buckets, n_buckets buckets: the same distances, ~10x faster on the city's 68,000-hub graph,
    where the run's direct ride times took 16 s of a 20-minute city-1000), else the binary heap."""
    n = indptr.shape[0] - 1
    m = indices.shape[0] + 1
    for g in prange(hubs.shape[0]):
        is_target = np.zeros(n, np.bool_)
        count = 0
        for k in range(group_ptr[g], group_ptr[g + 1]):
            h = dst_hub[pair_of[k]]
            if not is_target[h]:
                is_target[h] = True
                count += 1
        if width > 0:
            dist = np.full(n, np.inf)
            _search_buckets(indptr, indices, weights, hubs[g], limit, width, np.full(n_buckets, -1, np.int64),
                            np.empty(m, np.int64), np.empty(m, np.int64), dist, is_target, count)
        else:
            dist = _bounded_dijkstra(indptr, indices, weights, hubs[g], limit, is_target, count)
        for k in range(group_ptr[g], group_ptr[g + 1]):
            p = pair_of[k]
            value = src_tail[p] + dist[dst_hub[p]] + dst_head[p]
            if src_chain[p] >= 0 and src_chain[p] == dst_chain[p] and dst_pos[p] >= src_pos[p]:
                value = min(value, dst_pos[p] - src_pos[p])
            if src_node[p] == dst_node[p]:
                value = 0.0
            out[p] = value if value <= limit else np.inf


@njit(cache=True)
def _local_search(indptr, indices, weights, source, radius, dist, touched, key, val):
    """Bounded Dijkstra on the full lane graph: fills dist (inf beforehand) up to radius [m]; returns how many
    entries of touched it wrote (the caller resets them)."""
    m = 0
    size = 1
    key[0], val[0] = 0.0, source
    dist[source] = 0.0
    touched[m] = source
    m += 1
    while size > 0:
        d, u, size = heap_pop(key, val, size)
        if d > dist[u]:
            continue
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = d + weights[e]
            if nd < dist[v] and nd <= radius and size < key.shape[0]:
                if not np.isfinite(dist[v]):
                    touched[m] = v
                    m += 1
                dist[v] = nd
                size = heap_push(key, val, size, nd, v)
    return m


@njit(cache=True, inline="always")
def _search_workspace(n):
    """One chunk's arrays for _local_search over n nodes: distances (all inf), touched nodes, heap keys, values."""
    return np.full(n, np.inf), np.empty(n, np.int64), np.empty(2 * n + 16), np.empty(2 * n + 16, np.int64)


@njit(cache=True, parallel=True)
def local_correction(indptr, indices, weights, src, group_ptr, members, dst, radius, out, n_chunks):
    """out[i] = min(out[i], exact lane-graph distance) wherever that distance is within radius [m].

    src: (G,) distinct sources; entries members[group_ptr[g]:group_ptr[g + 1]] of the flat out/dst leave src[g].
    One bounded search per source; each chunk of sources reuses one distance array and resets what it touched.
    """
    n = indptr.shape[0] - 1
    G = src.shape[0]
    for c in prange(n_chunks):
        dist, touched, key, val = _search_workspace(n)
        for g in range(c * G // n_chunks, (c + 1) * G // n_chunks):
            m = _local_search(indptr, indices, weights, src[g], radius, dist, touched, key, val)
            for k in range(group_ptr[g], group_ptr[g + 1]):
                i = members[k]
                if dist[dst[i]] < out[i]:
                    out[i] = dist[dst[i]]
            for q in range(m):
                dist[touched[q]] = np.inf


@njit(cache=True)
def _search_tree(indptr, indices, weights, source, limit, dist, key, val):
    """Shortest distances [m] from source into dist (H,) (np.inf beforehand), settled up to limit [m].

    key / val: heap scratch of at least nnz + 1 entries (an edge is relaxed at most once per settled node, so the
    lazy heap never holds more): no capacity checks in the loop, about 30 % faster than _bounded_dijkstra.
    """
    size = 1
    key[0], val[0] = 0.0, source
    dist[source] = 0.0
    while size > 0:
        d, u, size = heap_pop(key, val, size)
        if d > dist[u]:
            continue  # stale entry
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = d + weights[e]
            if nd < dist[v] and nd <= limit:
                dist[v] = nd
                size = heap_push(key, val, size, nd, v)


@njit(cache=True)
def _search_buckets(indptr, indices, weights, source, limit, width, head, e_node, e_next, dist, is_target,
                    n_targets):
    """_search_tree with a bucket queue (Dial): buckets of `width` [m] at most half the shortest edge, so a node's
    label is final once its bucket comes up (relaxing it lands at least two buckets later) and no heap is kept.

    head: (B,) -1 filled, B > longest edge / width + 1 (the buckets form a ring); e_node / e_next: (nnz + 1,)
    scratch for the buckets' linked entries; dist: (H,) np.inf beforehand. Same distances as the heap, ~3x faster.
    n_targets > 0: stop once that many nodes flagged in is_target (H,) bool are settled (their flags are cleared;
    other labels are then upper bounds); 0: settle everything up to limit (is_target unread).
    """
    n_buckets = head.shape[0]
    e_node[0], e_next[0], head[0] = source, -1, 0
    m, pending, b = 1, 1, 0
    dist[source] = 0.0
    while pending > 0:
        slot = b % n_buckets
        while head[slot] >= 0:
            k = head[slot]
            head[slot] = e_next[k]
            pending -= 1
            u = e_node[k]
            d = dist[u]
            if int(d / width) != b:
                continue  # stale: u got a shorter label, in an earlier bucket
            if n_targets > 0 and is_target[u]:
                is_target[u] = False
                n_targets -= 1
                if n_targets == 0:
                    return
            for e in range(indptr[u], indptr[u + 1]):
                v = indices[e]
                nd = d + weights[e]
                if nd < dist[v] and nd <= limit:
                    dist[v] = nd
                    s = int(nd / width) % n_buckets
                    e_node[m], e_next[m], head[s] = v, head[s], m
                    m += 1
                    pending += 1
        b += 1


@njit(cache=True, parallel=True)
def many_to_many_limits(indptr, indices, weights, hubs, hub_limit, group_ptr, group_src, src_node, src_tail,
                         src_chain, src_pos, src_limit, dst_node, dst_hub, dst_head, dst_chain, dst_pos, width,
                         n_buckets, out):
    """many_to_many with a bound per source: out[s, d] [m] is np.inf beyond src_limit[s] [m]; the search from
    hubs[g] stops at hub_limit[g] (the largest bound of its sources, minus their tails). width > 0: bucket-queue
    searches (_search_buckets, n_buckets buckets), else the binary heap."""
    D = dst_node.shape[0]
    n = indptr.shape[0] - 1
    m = indices.shape[0] + 1
    for g in prange(hubs.shape[0]):
        dist = np.full(n, np.inf)
        if width > 0:
            _search_buckets(indptr, indices, weights, hubs[g], hub_limit[g], width, np.full(n_buckets, -1, np.int64),
                            np.empty(m, np.int64), np.empty(m, np.int64), dist, np.zeros(0, np.bool_), 0)
        else:
            _search_tree(indptr, indices, weights, hubs[g], hub_limit[g], dist, np.empty(m), np.empty(m, np.int64))
        _write_rows(out, group_src[group_ptr[g]:group_ptr[g + 1]], dist, src_limit, src_node, src_tail, src_chain,
                    src_pos, dst_node, dst_hub, dst_head, dst_chain, dst_pos)


@njit(cache=True, parallel=True)
def local_correction_block(indptr, indices, weights, src, group_ptr, rows, col_head, col_next, radius, out,
                            n_chunks):
    """out[i, j] = min(out[i, j], exact lane-graph distance) for a block, wherever that distance is within radius.

    src: (G,) distinct source nodes, rows[group_ptr[g]:group_ptr[g + 1]] the rows of out leaving src[g];
    col_head: (P,) first column of out whose destination is node p (-1 if none), col_next: (D,) the next column
    with the same node (-1 at the end). One bounded search per source; only the nodes it touched are looked up,
    so the cost is independent of the number of columns.
    """
    n = indptr.shape[0] - 1
    G = src.shape[0]
    for c in prange(n_chunks):
        dist, touched, key, val = _search_workspace(n)
        for g in range(c * G // n_chunks, (c + 1) * G // n_chunks):
            m = _local_search(indptr, indices, weights, src[g], radius, dist, touched, key, val)
            for q in range(m):
                u = touched[q]
                j = col_head[u]
                while j >= 0:
                    for k in range(group_ptr[g], group_ptr[g + 1]):
                        i = rows[k]
                        if dist[u] < out[i, j]:
                            out[i, j] = dist[u]
                    j = col_next[j]
            for q in range(m):
                dist[touched[q]] = np.inf
