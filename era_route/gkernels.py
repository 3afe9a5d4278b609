"""Numba kernels of the global route: a weighted shortest-path search on the GCell graph.
Not user API; `era_route.groute` owns the arrays and checks the arguments.

This module imports only numpy and numba.

Graph. A node is a GCell on a layer, flat index n = (l * R + i) * C + j for L layers of
R x C GCells. Its neighbours, in this fixed order: east (j+1), west (j-1), north (i+1),
south (i-1), up (l+1), down (l-1). Every edge has one index into a flat cost array:

    east-west   (l, i, j)-(l, i, j+1):   e = (l * R + i) * (C - 1) + j
    north-south (l, i, j)-(l, i+1, j):   e = OV + (l * (R - 1) + i) * C + j,  OV = L * R * (C - 1)
    via         (l, i, j)-(l+1, i, j):   e = OU + (l * R + i) * C + j,        OU = OV + L * (R - 1) * C

Costs are int64 (exact arithmetic: no rounding question between the kernel and a slow
reference); a negative cost marks an edge that may not be used.

Search. A* with an admissible, consistent heuristic to the bounding box of the targets:
`hp` per GCell of planar distance and `hv` per layer (both no more than any usable edge
of their kind), so the first target popped is at the least cost. The open list is a
binary heap in preallocated arrays, ordered by (f, node): ties go to the lower node
index, so the result does not depend on anything but the inputs. Entries are never
decreased in place: a better g pushes again and the stale entry is skipped when popped.
Node state is stamped with a query number, so nothing proportional to the graph is
cleared between queries.
"""

from __future__ import annotations

import numpy as np
from numba import njit

NUMBA_OPTS = dict(cache=True, nogil=True)


@njit(**NUMBA_OPTS)
def _less(k1, n1, k2, n2):
    return k1 < k2 or (k1 == k2 and n1 < n2)


@njit(**NUMBA_OPTS)
def _push(hkey, hnode, size, key, node):
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if _less(key, node, hkey[p], hnode[p]):
            hkey[i] = hkey[p]
            hnode[i] = hnode[p]
            i = p
        else:
            break
    hkey[i] = key
    hnode[i] = node
    return size + 1


@njit(**NUMBA_OPTS)
def _pop(hkey, hnode, size):
    """Remove the heap's top (the caller has read it); returns the new size."""
    size -= 1
    key = hkey[size]
    node = hnode[size]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= size:
            break
        b = a + 1
        if b < size and _less(hkey[b], hnode[b], hkey[a], hnode[a]):
            a = b
        if _less(hkey[a], hnode[a], key, node):
            hkey[i] = hkey[a]
            hnode[i] = hnode[a]
            i = a
        else:
            break
    if size > 0:
        hkey[i] = key
        hnode[i] = node
    return size


@njit(**NUMBA_OPTS)
def _h(l, i, j, box, hp, hv):
    di = 0
    if i < box[2]:
        di = box[2] - i
    elif i > box[3]:
        di = i - box[3]
    dj = 0
    if j < box[4]:
        dj = box[4] - j
    elif j > box[5]:
        dj = j - box[5]
    dl = 0
    if l < box[0]:
        dl = box[0] - l
    elif l > box[1]:
        dl = l - box[1]
    return hp * (di + dj) + hv * dl


@njit(**NUMBA_OPTS)
def search(cost, L, R, C, sources, targets, box, window, hp, hv,
           g, pred, mark, tmark, gen, hkey, hnode):
    """Least-cost path from any of `sources` to any of `targets` (flat node indices).

    box: (l0, l1, i0, i1, j0, j1) inclusive bounding box of the targets (the heuristic);
    window: (i0, i1, j0, j1) half-open rows / cols the search may enter (sources outside
    it still start). g, pred, mark, tmark: per-node int64 / int64 / int32 / int32 scratch,
    valid for this query where mark (tmark) == gen; hkey, hnode: heap storage of at least
    7 * L * R * C + len(sources) entries. Returns (target reached or -1, nodes expanded).
    """
    OV = L * R * (C - 1)
    OU = OV + L * (R - 1) * C
    RC = R * C
    for t in range(targets.shape[0]):
        tmark[targets[t]] = gen
    size = 0
    for s in range(sources.shape[0]):
        n = sources[s]
        if mark[n] == gen:
            continue
        mark[n] = gen
        g[n] = 0
        pred[n] = -1
        l = n // RC
        i = (n - l * RC) // C
        j = n - l * RC - i * C
        size = _push(hkey, hnode, size, _h(l, i, j, box, hp, hv), n)
    expanded = 0
    while size > 0:
        key = hkey[0]
        n = hnode[0]
        size = _pop(hkey, hnode, size)
        l = n // RC
        i = (n - l * RC) // C
        j = n - l * RC - i * C
        gn = g[n]
        if key != gn + _h(l, i, j, box, hp, hv):
            continue  # a stale entry: n was pushed again with a lower g
        expanded += 1
        if tmark[n] == gen:
            return n, expanded
        for d in range(6):
            if d == 0:
                if j + 1 >= C or j + 1 >= window[3]:
                    continue
                m = n + 1
                e = (l * R + i) * (C - 1) + j
            elif d == 1:
                if j == 0 or j - 1 < window[2]:
                    continue
                m = n - 1
                e = (l * R + i) * (C - 1) + j - 1
            elif d == 2:
                if i + 1 >= R or i + 1 >= window[1]:
                    continue
                m = n + C
                e = OV + (l * (R - 1) + i) * C + j
            elif d == 3:
                if i == 0 or i - 1 < window[0]:
                    continue
                m = n - C
                e = OV + (l * (R - 1) + i - 1) * C + j
            elif d == 4:
                if l + 1 >= L:
                    continue
                m = n + RC
                e = OU + (l * R + i) * C + j
            else:
                if l == 0:
                    continue
                m = n - RC
                e = OU + ((l - 1) * R + i) * C + j
            w = cost[e]
            if w < 0:
                continue
            gm = gn + w
            if mark[m] == gen and g[m] <= gm:
                continue
            mark[m] = gen
            g[m] = gm
            pred[m] = n
            ml = m // RC
            mi = (m - ml * RC) // C
            mj = m - ml * RC - mi * C
            size = _push(hkey, hnode, size, gm + _h(ml, mi, mj, box, hp, hv), m)
    return -1, expanded


@njit(**NUMBA_OPTS)
def trace(pred, node, out):
    """Nodes from `node` back to its search's source into `out`; returns how many."""
    k = 0
    while node >= 0:
        out[k] = node
        k += 1
        node = pred[node]
    return k


@njit(**NUMBA_OPTS)
def path_edges(nodes, L, R, C, out):
    """Edge index of each step of a node path (consecutive nodes adjacent) into `out`."""
    OV = L * R * (C - 1)
    OU = OV + L * (R - 1) * C
    RC = R * C
    for k in range(nodes.shape[0] - 1):
        a = min(nodes[k], nodes[k + 1])
        b = max(nodes[k], nodes[k + 1])
        l = a // RC
        i = (a - l * RC) // C
        j = a - l * RC - i * C
        if b - a == 1:
            out[k] = (l * R + i) * (C - 1) + j
        elif b - a == C:
            out[k] = OV + (l * (R - 1) + i) * C + j
        else:
            out[k] = OU + (l * R + i) * C + j
    return nodes.shape[0] - 1


@njit(**NUMBA_OPTS)
def grow_tree(cost, L, R, C, pin_nodes, pin_ptr, window, hp, hv, g, pred, mark, tmark, gen,
              intree, tgen, hkey, hnode, tree, edges, targets, labels, path):
    """One net's tree: from pin 0, join the nearest unconnected pin (least cost to any of
    its nodes) by `search`, from every node of the tree so far, until all pins are on it.

    Pin q's nodes are pin_nodes[pin_ptr[q]:pin_ptr[q+1]] (none empty). Each search stays in
    the bounding box of tree and targets grown by `window` + half its larger side (rows and
    cols), and takes the whole graph if it finds nothing there (window < 0: at once).
    gen: the first query stamp to use (one per search); intree == tgen marks the tree.
    tree, edges, path: buffers of the node count; targets, labels: of len(pin_nodes).
    Returns (tree nodes, edges, complete, expanded, next gen); the tree nodes and edges are
    the first entries of `tree` and `edges`, each once.
    """
    P = pin_ptr.shape[0] - 1
    RC = R * C
    done = np.zeros(P, np.bool_)
    nt = 0
    for k in range(pin_ptr[0], pin_ptr[1]):
        n = pin_nodes[k]
        if intree[n] != tgen:
            intree[n] = tgen
            tree[nt] = n
            nt += 1
    done[0] = True
    for q in range(1, P):
        for k in range(pin_ptr[q], pin_ptr[q + 1]):
            if intree[pin_nodes[k]] == tgen:
                done[q] = True
                break
        if done[q]:
            for k in range(pin_ptr[q], pin_ptr[q + 1]):
                n = pin_nodes[k]
                if intree[n] != tgen:
                    intree[n] = tgen
                    tree[nt] = n
                    nt += 1
    ne = 0
    expanded = 0
    box = np.zeros(6, np.int64)
    win = np.zeros(4, np.int64)
    while True:
        m = 0
        for q in range(P):
            if done[q]:
                continue
            for k in range(pin_ptr[q], pin_ptr[q + 1]):
                targets[m] = pin_nodes[k]
                labels[m] = q
                m += 1
        if m == 0:
            return nt, ne, True, expanded, gen
        box[0] = L
        box[1] = -1
        box[2] = R
        box[3] = -1
        box[4] = C
        box[5] = -1
        for k in range(m):
            n = targets[k]
            l = n // RC
            i = (n - l * RC) // C
            j = n - l * RC - i * C
            box[0] = min(box[0], l)
            box[1] = max(box[1], l)
            box[2] = min(box[2], i)
            box[3] = max(box[3], i)
            box[4] = min(box[4], j)
            box[5] = max(box[5], j)
        i0, i1, j0, j1 = box[2], box[3], box[4], box[5]
        for k in range(nt):
            n = tree[k]
            l = n // RC
            i = (n - l * RC) // C
            j = n - l * RC - i * C
            i0 = min(i0, i)
            i1 = max(i1, i)
            j0 = min(j0, j)
            j1 = max(j1, j)
        found = -1
        for attempt in range(2):
            if attempt == 0 and window >= 0:
                mg = window + max(i1 - i0, j1 - j0) // 2
                win[0] = max(i0 - mg, 0)
                win[1] = min(i1 + mg + 1, R)
                win[2] = max(j0 - mg, 0)
                win[3] = min(j1 + mg + 1, C)
                if win[0] == 0 and win[1] == R and win[2] == 0 and win[3] == C:
                    continue
            elif attempt == 0:
                continue
            else:
                win[0] = 0
                win[1] = R
                win[2] = 0
                win[3] = C
            gen += 1
            found, exp = search(cost, L, R, C, tree[:nt], targets[:m], box, win, hp, hv,
                                g, pred, mark, tmark, gen, hkey, hnode)
            expanded += exp
            if found >= 0:
                break
        if found < 0:
            return nt, ne, False, expanded, gen
        np_ = trace(pred, found, path)
        # path[0] is the target, path[np_ - 1] a tree node; only the target is a target
        for k in range(np_ - 1):
            a = path[k]
            b = path[k + 1]
            lo = min(a, b)
            hi = max(a, b)
            l = lo // RC
            i = (lo - l * RC) // C
            j = lo - l * RC - i * C
            if hi - lo == 1:
                edges[ne] = (l * R + i) * (C - 1) + j
            elif hi - lo == C:
                edges[ne] = L * R * (C - 1) + (l * (R - 1) + i) * C + j
            else:
                edges[ne] = L * R * (C - 1) + L * (R - 1) * C + (l * R + i) * C + j
            ne += 1
        for k in range(np_):
            n = path[k]
            if intree[n] != tgen:
                intree[n] = tgen
                tree[nt] = n
                nt += 1
        for k in range(m):
            if targets[k] == found and not done[labels[k]]:
                q = labels[k]
                done[q] = True
                for kk in range(pin_ptr[q], pin_ptr[q + 1]):
                    n = pin_nodes[kk]
                    if intree[n] != tgen:
                        intree[n] = tgen
                        tree[nt] = n
                        nt += 1


def warmup() -> None:
    """Compile (or load from cache) the kernels on a tiny graph."""
    L, R, C = 2, 2, 2
    n = L * R * C
    cost = np.ones(L * R * (C - 1) + L * (R - 1) * C + (L - 1) * R * C, dtype=np.int64)
    g = np.zeros(n, np.int64)
    pred = np.zeros(n, np.int64)
    mark = np.zeros(n, np.int32)
    tmark = np.zeros(n, np.int32)
    hk = np.zeros(7 * n + 1, np.int64)
    hn = np.zeros(7 * n + 1, np.int64)
    box = np.array([1, 1, 1, 1, 1, 1], np.int64)
    win = np.array([0, R, 0, C], np.int64)
    found, _ = search(cost, L, R, C, np.array([0], np.int64), np.array([n - 1], np.int64), box, win,
                      np.int64(1), np.int64(1), g, pred, mark, tmark, np.int32(1), hk, hn)
    out = np.zeros(n, np.int64)
    k = trace(pred, found, out)
    path_edges(out[:k][::-1].copy(), L, R, C, np.zeros(n, np.int64))
    pins = np.array([0, n - 1], np.int64)
    ptr = np.array([0, 1, 2], np.int64)
    grow_tree(cost, L, R, C, pins, ptr, 1, np.int64(1), np.int64(1), g, pred, mark, tmark, np.int32(1),
              np.zeros(n, np.int64), np.int64(1), hk, hn, np.zeros(n, np.int64), np.zeros(n, np.int64),
              np.zeros(2, np.int64), np.zeros(2, np.int64), np.zeros(n, np.int64))
