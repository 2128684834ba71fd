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

from codrive_cli.service.contraction import ChainContraction, contract_chains, thin_lane_changes
from codrive_cli.service.searches import (local_correction, local_correction_block, many_to_many,
                                          many_to_many_limits, pair_searches)

__all__ = ["ChainContraction", "RoadTravel", "TravelTable", "contract_chains", "euclidean_times",
           "thin_lane_changes"]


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

    def node_distances(self, src: np.ndarray, dst: np.ndarray, limit_m: float = np.inf,
                       backward: bool = False) -> np.ndarray:
        """(S, D) float64 road distances [m] from nodes src (S,) to nodes dst (D,); np.inf beyond limit_m.

        backward=True searches once per distinct destination hub on the reversed graph instead of once per source
        hub: the same distances, cheaper when D << S."""
        src = np.asarray(src, np.int64).reshape(-1)
        dst = np.asarray(dst, np.int64).reshape(-1)
        q, other = (dst, src) if backward else (src, dst)
        out = np.full((len(q), len(other)), np.inf)
        if not len(src) or not len(dst):
            return out.T if backward else out
        g, q_hub, q_tail, q_pos, o_hub, o_head, o_pos = self._search_ends(q, other, backward)
        hubs, group_ptr, order = _groups(q_hub)
        chain = self.contraction.chain
        many_to_many(g[0], g[1], g[2], hubs, group_ptr, order, q, q_tail, chain[q], q_pos,
                     other, o_hub, o_head, chain[other], o_pos, float(limit_m), out)
        return self._correct(src, dst, np.ascontiguousarray(out.T) if backward else out)

    def _search_ends(self, q: np.ndarray, other: np.ndarray, backward: bool) -> tuple:
        """The hub graph (CSR arrays) and both ends of searches from query nodes q to nodes other: (graph, q's entry
        hub, its tail to that hub [m], its chain position [m], other's exit hub, its head from that hub [m], its
        chain position [m]). Backward, the destinations are the sources on the reversed graph, positions negated so
        that "ahead on the same chain" keeps its meaning."""
        c = self.contraction
        if backward:
            return (self._rev_csr, c.hub_index[c.up_hub[q]], c.up_m[q], -c.up_m[q],
                    c.hub_index[c.down_hub[other]], c.down_m[other], -c.up_m[other])
        return (self._hub_csr, c.hub_index[c.down_hub[q]], c.down_m[q], c.up_m[q],
                c.hub_index[c.up_hub[other]], c.up_m[other], c.up_m[other])

    def pair_distances(self, src: np.ndarray, dst: np.ndarray, limit_m: float = np.inf) -> np.ndarray:
        """(P,) road distances [m] from src[p] to dst[p]: searches grouped by source hub, each stopped once its
        targets are settled."""
        src = np.asarray(src, np.int64).reshape(-1)
        dst = np.asarray(dst, np.int64).reshape(-1)
        out = np.full(len(src), np.inf)
        if not len(src):
            return out
        g, q_hub, q_tail, q_pos, o_hub, o_head, o_pos = self._search_ends(src, dst, backward=False)
        hubs, group_ptr, order = _groups(q_hub)
        chain = self.contraction.chain
        width, n_buckets = self._buckets()
        pair_searches(g[0], g[1], g[2], hubs, group_ptr, order, src, q_tail, chain[src], q_pos,
                      dst, o_hub, o_head, chain[dst], o_pos, float(limit_m), width, n_buckets, out)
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
        g, q_hub, q_tail, q_pos, o_hub, o_head, o_pos = self._search_ends(q, other, backward)
        hubs, group_ptr, order = _groups(q_hub)
        # a hub's search serves every query node behind it: the largest bound of the group, less its tail
        hub_limit = np.maximum.reduceat((limit - q_tail)[order], group_ptr[:-1]) if len(order) else np.zeros(0)
        width, n_buckets = self._buckets()
        many_to_many_limits(g[0], g[1], g[2], hubs, hub_limit, group_ptr, order, q, q_tail, c.chain[q], q_pos,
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
        local_correction_block(f[0], f[1], f[2], uniq, group_ptr, rows, col_head, col_next, self.local_radius_m,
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
        local_correction(f[0], f[1], f[2], uniq, group_ptr, order, np.asarray(dst, np.int64), self.local_radius_m,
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
