"""Road travel distances and times between many points, fast enough for city-scale batch dispatch.

The lane graph has a node every metre or so, but most nodes lie on chains (one way in, one way out). The oracle
contracts those chains once per network: the remaining "hubs" (branch and merge points, lane-change ends) form a
graph about 7x smaller. A road distance from node u to node v is then

    d(u, v) = down_m[u] + H[down_hub[u], up_hub[v]] + up_m[v]

(down_hub: the first hub reached from u, up_hub: the last hub passed before v, H: hub-to-hub shortest paths),
or simply up_m[v] - up_m[u] when v lies ahead of u on the same chain. H comes from bounded Dijkstra searches
on the hub graph, one per distinct source hub, in parallel (numba prange); each fills its sources' rows directly,
so no (sources, hubs) block is ever held.

`TravelTable` is the per-cycle cache: all pairwise distances among the points a dispatch batch touches, computed
once, then looked up by local index.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numba import njit, prange


@dataclass(frozen=True)
class ChainContraction:
    """The lane graph with degree-1 chains contracted, for one network.

    is_hub: (P,) bool; hub_index: (P,) int64 index into the hub graph, -1 for chain nodes.
    down_hub / down_m: (P,) the first hub reached from each node and the distance to it [m] (itself, 0 for hubs).
    up_hub / up_m: (P,) the last hub before each node and the distance from it [m] (itself, 0 for hubs).
    chain: (P,) id of the chain a node lies on (its first node), -1 for hubs.
    hub_graph: (H, H) csr_matrix of hub-to-hub road lengths [m].
    """

    is_hub: np.ndarray
    hub_index: np.ndarray
    down_hub: np.ndarray
    down_m: np.ndarray
    up_hub: np.ndarray
    up_m: np.ndarray
    chain: np.ndarray
    hub_graph: sp.csr_matrix


def _unique_neighbour(graph: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """(P,) the first neighbour of each row and the edge weight (-1, 0 for rows without one)."""
    n = graph.shape[0]
    deg = np.diff(graph.indptr)
    nxt = np.full(n, -1, np.int64)
    w = np.zeros(n)
    has = deg > 0
    nxt[has] = graph.indices[graph.indptr[:-1][has]]
    w[has] = graph.data[graph.indptr[:-1][has]]
    return nxt, w


def _jump_to_hub(step: np.ndarray, step_w: np.ndarray, is_hub: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Follow `step` from every node until a hub, by pointer doubling: (hub, distance [m], resolved mask)."""
    n = len(step)
    ptr = np.where(is_hub, np.arange(n), step)
    dist = np.where(is_hub, 0.0, step_w)
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        ok = ptr >= 0
        done = np.zeros(n, bool)
        done[ok] = is_hub[ptr[ok]]
        if done[ok].all() and ok.all():
            break
        move = ok & ~done
        dist[move] += dist[ptr[move]]
        ptr[move] = ptr[ptr[move]]
    resolved = (ptr >= 0) & is_hub[np.maximum(ptr, 0)]
    return ptr, dist, resolved


def thin_lane_changes(graph: sp.csr_matrix, node_lane: np.ndarray, every: int) -> sp.csr_matrix:
    """The lane graph with lane-change edges kept only once per `every` nodes along each lane (per target lane).

    Lane graphs offer a lane change at nearly every node of a multi-lane road, so every such node is a branch
    point and the hub graph stays large. Keeping the first lane change of each block of `every` consecutive
    nodes keeps every opportunity region (a change happens at most every - 1 nodes later, on a parallel lane) and
    only lengthens paths (edges are removed, never added). Lane nodes are consecutive indices in driving order;
    lane-change edges are those between lanes that do not leave a lane's last node.
    """
    graph = sp.csr_matrix(graph)
    if every <= 1:
        return graph
    n = graph.shape[0]
    node_lane = np.asarray(node_lane, np.int64)
    lane_first = np.full(node_lane.max() + 1, n, np.int64)
    np.minimum.at(lane_first, node_lane, np.arange(n))
    is_last = np.r_[node_lane[1:] != node_lane[:-1], True]
    coo = graph.tocoo()
    change = (node_lane[coo.row] != node_lane[coo.col]) & ~is_last[coo.row]
    rows, cols = coo.row[change], coo.col[change]
    block = (rows - lane_first[node_lane[rows]]) // every
    key = np.column_stack((node_lane[rows], node_lane[cols], block))
    order = np.lexsort((rows, key[:, 2], key[:, 1], key[:, 0]))
    boundary = np.any(key[order][1:] != key[order][:-1], axis=1)
    first_or_last = np.r_[True, boundary] | np.r_[boundary, True]
    keep = ~change
    keep[np.flatnonzero(change)[order[first_or_last]]] = True
    return sp.csr_matrix((coo.data[keep], (coo.row[keep], coo.col[keep])), shape=graph.shape)


def contract_chains(graph: sp.csr_matrix) -> ChainContraction:
    """Contract every node with exactly one in-edge and one out-edge (graph: (P, P) csr, weights [m])."""
    graph = sp.csr_matrix(graph)
    n = graph.shape[0]
    out_deg = np.diff(graph.indptr)
    in_deg = np.bincount(graph.indices, minlength=n)
    is_hub = (out_deg != 1) | (in_deg != 1)
    succ, succ_w = _unique_neighbour(graph)
    rev = graph.T.tocsr()
    pred, pred_w = _unique_neighbour(rev)
    while True:
        down_hub, down_m, ok_down = _jump_to_hub(succ, succ_w, is_hub)
        up_hub, up_m, ok_up = _jump_to_hub(pred, pred_w, is_hub)
        stuck = ~(ok_down & ok_up)
        if not stuck.any():
            break
        is_hub = is_hub | stuck  # a chain closed on itself: its nodes become hubs
    # A chain's id is its head, the chain node right after the upstream hub: walk back by pointer doubling
    # (heads point to themselves, so every chain node converges on its own head).
    chain = np.full(n, -1, np.int64)
    chain_nodes = np.flatnonzero(~is_hub)
    head_ptr = np.arange(n)
    head_ptr[chain_nodes] = np.where(is_hub[pred[chain_nodes]], chain_nodes, pred[chain_nodes])
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        nxt = head_ptr[head_ptr]
        if np.array_equal(nxt, head_ptr):
            break
        head_ptr = nxt
    chain[chain_nodes] = head_ptr[chain_nodes]

    hubs = np.flatnonzero(is_hub)
    hub_index = np.full(n, -1, np.int64)
    hub_index[hubs] = np.arange(len(hubs))
    coo = graph.tocoo()
    src_ok = is_hub[coo.row]
    rows, cols, w = coo.row[src_ok], coo.col[src_ok], coo.data[src_ok]
    w = w + down_m[cols]
    cols = down_hub[cols]
    a, b = hub_index[rows], hub_index[cols]
    order = np.lexsort((w, b, a))
    a, b, w = a[order], b[order], w[order]
    keep = np.ones(len(a), bool)
    keep[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])  # the shortest of parallel edges
    hub_graph = sp.csr_matrix((w[keep], (a[keep], b[keep])), shape=(len(hubs), len(hubs)))
    return ChainContraction(is_hub, hub_index, down_hub, down_m, up_hub, up_m, chain, hub_graph)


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
def _many_to_many(indptr, indices, weights, hubs, group_ptr, group_src, src_node, src_tail, src_chain, src_pos,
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
def _pair_searches(indptr, indices, weights, hubs, group_ptr, pair_of, src_node, src_tail, src_chain, src_pos,
                   dst_node, dst_hub, dst_head, dst_chain, dst_pos, limit, out):
    """out[p] [m] for pairs p = pair_of[group_ptr[g]:group_ptr[g + 1]] leaving source hub hubs[g]: one search per
    hub, stopped as soon as that group's target hubs are settled (cheap for short legs)."""
    n = indptr.shape[0] - 1
    for g in prange(hubs.shape[0]):
        is_target = np.zeros(n, np.bool_)
        count = 0
        for k in range(group_ptr[g], group_ptr[g + 1]):
            h = dst_hub[pair_of[k]]
            if not is_target[h]:
                is_target[h] = True
                count += 1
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
def _local_correction(indptr, indices, weights, src, group_ptr, members, dst, radius, out, n_chunks):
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
def _search_buckets(indptr, indices, weights, source, limit, width, head, e_node, e_next, dist):
    """_search_tree with a bucket queue (Dial): buckets of `width` [m] at most half the shortest edge, so a node's
    label is final once its bucket comes up (relaxing it lands at least two buckets later) and no heap is kept.

    head: (B,) -1 filled, B > longest edge / width + 1 (the buckets form a ring); e_node / e_next: (nnz + 1,)
    scratch for the buckets' linked entries; dist: (H,) np.inf beforehand. Same distances as the heap, ~3x faster.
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
def _many_to_many_limits(indptr, indices, weights, hubs, hub_limit, group_ptr, group_src, src_node, src_tail,
                         src_chain, src_pos, src_limit, dst_node, dst_hub, dst_head, dst_chain, dst_pos, width,
                         n_buckets, out):
    """_many_to_many with a bound per source: out[s, d] [m] is np.inf beyond src_limit[s] [m]; the search from
    hubs[g] stops at hub_limit[g] (the largest bound of its sources, minus their tails). width > 0: bucket-queue
    searches (_search_buckets, n_buckets buckets), else the binary heap."""
    D = dst_node.shape[0]
    n = indptr.shape[0] - 1
    m = indices.shape[0] + 1
    for g in prange(hubs.shape[0]):
        dist = np.full(n, np.inf)
        if width > 0:
            _search_buckets(indptr, indices, weights, hubs[g], hub_limit[g], width, np.full(n_buckets, -1, np.int64),
                            np.empty(m, np.int64), np.empty(m, np.int64), dist)
        else:
            _search_tree(indptr, indices, weights, hubs[g], hub_limit[g], dist, np.empty(m), np.empty(m, np.int64))
        _write_rows(out, group_src[group_ptr[g]:group_ptr[g + 1]], dist, src_limit, src_node, src_tail, src_chain,
                    src_pos, dst_node, dst_hub, dst_head, dst_chain, dst_pos)


@njit(cache=True, parallel=True)
def _local_correction_block(indptr, indices, weights, src, group_ptr, rows, col_head, col_next, radius, out,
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


def _groups(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Entries grouped by key, for the per-source kernels: (distinct keys (G,), group_ptr (G+1,), order (K,)),
    entries order[group_ptr[g]:group_ptr[g + 1]] having key distinct[g]; all int64."""
    order = np.argsort(keys, kind="stable")
    distinct, first = np.unique(keys[order], return_index=True)
    return distinct.astype(np.int64), np.r_[first, len(keys)].astype(np.int64), order.astype(np.int64)


class RoadTravel:
    """Road distances [m] and times [s] at `speed_mps` on one RoadNetwork (contracted once, at construction).

    All matrix queries take node indices (snap points with `snap`) and an optional search bound `limit_m`:
    pairs farther than the bound come back as np.inf, as do unreachable ones.
    """

    def __init__(self, network, speed_mps: float, lane_change_every: int | None = None):
        if not speed_mps > 0:
            raise ValueError(f"speed_mps must be positive, got {speed_mps}")
        self.network = network
        self.speed_mps = float(speed_mps)
        graph = network.graph
        self.local_radius_m = 0.0
        if lane_change_every and lane_change_every > 1:
            # searches on the thinned graph, exact within a few blocks of every source (see thin_lane_changes)
            graph = thin_lane_changes(network.graph, network.node_lane, int(lane_change_every))
            full = sp.csr_matrix(network.graph)
            self._full_csr = (full.indptr.astype(np.int64), full.indices.astype(np.int64), full.data.astype(np.float64))
            self.local_radius_m = 4.0 * lane_change_every * float(getattr(network, "interp_step_m", 1.0)) + 30.0
        self.contraction = contract_chains(graph)
        h = self.contraction.hub_graph
        self._hub_csr = (h.indptr.astype(np.int64), h.indices.astype(np.int64), h.data.astype(np.float64))
        r = h.T.tocsr()
        r.sort_indices()
        self._rev_csr = (r.indptr.astype(np.int64), r.indices.astype(np.int64), r.data.astype(np.float64))

    def snap(self, xy, heading=None) -> np.ndarray:
        """(N,) node indices for points xy (N, 2) [m]; with headings (N,) [rad], heading-compatible nodes."""
        return self.network.nearest_nodes(np.asarray(xy, float).reshape(-1, 2), heading)

    def node_distances(self, src: np.ndarray, dst: np.ndarray, limit_m: float = np.inf) -> np.ndarray:
        """(S, D) float64 road distances [m] from nodes src (S,) to nodes dst (D,); np.inf beyond limit_m."""
        c = self.contraction
        src = np.asarray(src, np.int64).reshape(-1)
        dst = np.asarray(dst, np.int64).reshape(-1)
        out = np.full((len(src), len(dst)), np.inf)
        if not len(src) or not len(dst):
            return out
        hub_of_src = c.hub_index[c.down_hub[src]]
        hubs, group_ptr, order = _groups(hub_of_src)
        g = self._hub_csr
        _many_to_many(g[0], g[1], g[2], hubs, group_ptr, order,
                      src, c.down_m[src], c.chain[src], c.up_m[src],
                      dst, c.hub_index[c.up_hub[dst]], c.up_m[dst], c.chain[dst], c.up_m[dst], float(limit_m), out)
        return self._correct(src, dst, out)

    def node_distances_to(self, src: np.ndarray, dst: np.ndarray, limit_m: float = np.inf) -> np.ndarray:
        """Same as node_distances, by one backward search per distinct destination hub (cheaper when D << S)."""
        c = self.contraction
        src = np.asarray(src, np.int64).reshape(-1)
        dst = np.asarray(dst, np.int64).reshape(-1)
        out = np.full((len(dst), len(src)), np.inf)
        if not len(src) or not len(dst):
            return out.T
        hub_of_dst = c.hub_index[c.up_hub[dst]]
        hubs, group_ptr, order = _groups(hub_of_dst)
        g = self._rev_csr
        # on the reversed graph the destinations are sources: their entry hub and offset, positions negated so
        # "ahead on the same chain" keeps its meaning
        _many_to_many(g[0], g[1], g[2], hubs, group_ptr, order,
                      dst, c.up_m[dst], c.chain[dst], -c.up_m[dst],
                      src, c.hub_index[c.down_hub[src]], c.down_m[src], c.chain[src], -c.up_m[src], float(limit_m), out)
        return self._correct(src, dst, np.ascontiguousarray(out.T))

    def pair_distances(self, src: np.ndarray, dst: np.ndarray, limit_m: float = np.inf) -> np.ndarray:
        """(P,) road distances [m] from src[p] to dst[p]: searches grouped by source hub, each stopped once its
        targets are settled."""
        c = self.contraction
        src = np.asarray(src, np.int64).reshape(-1)
        dst = np.asarray(dst, np.int64).reshape(-1)
        out = np.full(len(src), np.inf)
        if not len(src):
            return out
        hub_of_src = c.hub_index[c.down_hub[src]]
        hubs, group_ptr, order = _groups(hub_of_src)
        g = self._hub_csr
        _pair_searches(g[0], g[1], g[2], hubs, group_ptr, order,
                       src, c.down_m[src], c.chain[src], c.up_m[src],
                       dst, c.hub_index[c.up_hub[dst]], c.up_m[dst], c.chain[dst], c.up_m[dst], float(limit_m), out)
        return self._correct_pairs(src, dst, out) if self.local_radius_m > 0 else out

    def bounded_distances(self, src: np.ndarray, dst: np.ndarray, limit_m: np.ndarray,
                          backward: bool = False) -> np.ndarray:
        """(S, D) road distances [m] from nodes src (S,) to nodes dst (D,), np.inf beyond a bound per query node:
        limit_m (S,) [m] per source, or with backward=True (D,) per destination (one backward search per distinct
        destination hub, cheaper when D << S). Within the bounds, the same values as node_distances."""
        c = self.contraction
        src = np.asarray(src, np.int64).reshape(-1)
        dst = np.asarray(dst, np.int64).reshape(-1)
        q, other = (dst, src) if backward else (src, dst)
        limit = np.broadcast_to(np.asarray(limit_m, float), q.shape).astype(float)
        out = np.full((len(q), len(other)), np.inf)
        if not len(src) or not len(dst):
            return out.T if backward else out
        if backward:   # the destinations are sources on the reversed graph; positions negated (see node_distances_to)
            g = self._rev_csr
            q_hub, q_tail, q_pos = c.hub_index[c.up_hub[q]], c.up_m[q], -c.up_m[q]
            o_hub, o_head, o_pos = c.hub_index[c.down_hub[other]], c.down_m[other], -c.up_m[other]
        else:
            g = self._hub_csr
            q_hub, q_tail, q_pos = c.hub_index[c.down_hub[q]], c.down_m[q], c.up_m[q]
            o_hub, o_head, o_pos = c.hub_index[c.up_hub[other]], c.up_m[other], c.up_m[other]
        hubs, group_ptr, order = _groups(q_hub)
        # a hub's search serves every query node behind it: the largest bound of the group, less its tail
        hub_limit = np.maximum.reduceat((limit - q_tail)[order], group_ptr[:-1]) if len(order) else np.zeros(0)
        width, n_buckets = self._buckets()
        _many_to_many_limits(g[0], g[1], g[2], hubs, hub_limit, group_ptr, order, q, q_tail, c.chain[q], q_pos,
                             limit, other, o_hub, o_head, c.chain[other], o_pos, width, n_buckets, out)
        out = np.ascontiguousarray(out.T) if backward else out
        return self._correct_block(src, dst, out) if self.local_radius_m > 0 else out

    def _buckets(self) -> tuple[float, int]:
        """(bucket width [m], bucket count) for bucket-queue searches on the hub graph: half its shortest edge; width 0
        (use the heap) when that edge is under 0.5 m, where a search would scan too many empty buckets."""
        if not hasattr(self, "_bucket_spec"):
            w = self._hub_csr[2]
            w_min = float(w.min()) if len(w) else 0.0
            self._bucket_spec = ((0.5 * w_min, int(np.ceil(float(w.max()) / (0.5 * w_min))) + 2) if w_min >= 0.5
                                 else (0.0, 1))
        return self._bucket_spec

    def _correct_block(self, src, dst, out):
        """_correct for a block out (S, D) through the touched nodes of each source's search (no flat pairs)."""
        n = self.network.graph.shape[0]
        col_head = np.full(n, -1, np.int64)
        col_next = np.full(len(dst), -1, np.int64)
        order = np.argsort(dst, kind="stable")   # linked lists of the columns of each node, ascending
        d_sorted = dst[order]
        same = np.r_[d_sorted[1:] == d_sorted[:-1], False]
        col_next[order[same]] = order[np.flatnonzero(same) + 1]
        first = np.r_[True, ~same[:-1]] if len(dst) else np.zeros(0, bool)
        col_head[d_sorted[first]] = order[first]
        uniq, group_ptr, rows = _groups(src)
        f = self._full_csr
        _local_correction_block(f[0], f[1], f[2], uniq, group_ptr, rows, col_head, col_next, self.local_radius_m,
                                out, max(1, min(len(uniq), 8)))
        return out

    def _correct(self, src, dst, out):
        """Exact distances for the pairs within local_radius_m, when the searches ran on a thinned graph.

        out: (S, D) for all of src x dst, corrected in place."""
        if self.local_radius_m > 0 and out.size:   # the block as flat pairs: out is C-contiguous, a view
            src, dst = np.asarray(src, np.int64), np.asarray(dst, np.int64)
            self._correct_flat(np.repeat(src, len(dst)), np.tile(dst, len(src)), out.reshape(-1))
        return out

    def _correct_pairs(self, src, dst, out):
        """_correct for pairs (src[p], dst[p]), out: (P,)."""
        self._correct_flat(src, dst, out)
        return out

    def _correct_flat(self, src, dst, out):
        uniq, group_ptr, order = _groups(src)
        f = self._full_csr
        _local_correction(f[0], f[1], f[2], uniq, group_ptr, order, np.asarray(dst, np.int64), self.local_radius_m,
                          out, max(1, min(len(uniq), 8)))

    def node_times(self, src: np.ndarray, dst: np.ndarray, limit_s: float = np.inf) -> np.ndarray:
        """(S, D) float64 travel times [s] at speed_mps; np.inf beyond limit_s."""
        return self.node_distances(src, dst, limit_s * self.speed_mps) / self.speed_mps

    def table(self, nodes: np.ndarray, limit_m: float = np.inf) -> "TravelTable":
        """All pairwise distances among `nodes` (K,), for one dispatch cycle."""
        unique, inverse = np.unique(np.asarray(nodes, np.int64).reshape(-1), return_inverse=True)
        return TravelTable(unique, self.node_distances(unique, unique, limit_m), self.speed_mps, inverse)


@lru_cache(maxsize=4)
def shared_road_travel(network, speed_mps: float) -> RoadTravel:
    """One RoadTravel per (network, speed [m/s]), shared by the stages of a run: the network is contracted once."""
    return RoadTravel(network, speed_mps)


@dataclass(frozen=True)
class TravelTable:
    """Cached pairwise road distances among a cycle's nodes.

    nodes: (K,) distinct node ids; distance_m: (K, K) [m], np.inf beyond the search bound; speed_mps: [m/s];
    index_of_input: (M,) index into nodes of each node given to RoadTravel.table (in the given order).
    """

    nodes: np.ndarray
    distance_m: np.ndarray
    speed_mps: float
    index_of_input: np.ndarray

    @property
    def time_s(self) -> np.ndarray:
        """(K, K) travel times [s]."""
        return self.distance_m / self.speed_mps

    def index(self, nodes) -> np.ndarray:
        """Local indices of node ids (each must be in the table)."""
        nodes = np.asarray(nodes, np.int64)
        idx = np.searchsorted(self.nodes, nodes)
        if np.any(idx >= len(self.nodes)) or np.any(self.nodes[np.minimum(idx, len(self.nodes) - 1)] != nodes):
            raise KeyError("node not in the travel table")
        return idx


def euclidean_times(xy_from: np.ndarray, xy_to: np.ndarray, speed_mps: float) -> np.ndarray:
    """(A, B) straight-line travel times [s] between points (A, 2), (B, 2) [m]: a synthetic oracle for tests."""
    a = np.asarray(xy_from, float).reshape(-1, 2)
    b = np.asarray(xy_to, float).reshape(-1, 2)
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]) / speed_mps
