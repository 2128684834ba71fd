"""Chain contraction of a lane graph: the hub graph the road-travel searches run on (service/travel.py).

The lane graph has a node every metre or so, but most nodes lie on chains (one way in, one way out). Contracting
those chains once per network leaves the "hubs" (branch and merge points, lane-change ends): a graph about 7x
smaller, with each node's first hub downstream, last hub upstream and the distances to them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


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
