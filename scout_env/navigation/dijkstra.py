"""8-connected shortest-path sweep on a grid (the hot loop of eq. 16), numba.

The grid is given as uint8 codes on a map padded by one cell of code 254 (blocked), so the
loops need no bounds checks; `lut[code]` is the cell's C_nav term a >= 0 (a < 0: blocked).
Step cost from cell u to its 8-neighbour v, with L = 1 (straight) or sqrt(2) (diagonal):

    step = L * ld + (L if length_weighted else 1) * lut[code[v]]

with ld = lambda_d * resolution. The start cell's own cost is never charged.

Two exact priority queues:
- `sweep_heap`: binary heap with lazy deletion (any non-negative weights; A* optional).
- `sweep_buckets`: bucket queue of width delta = the minimum step weight (needs ld > 0).
  Cells in the lowest bucket cannot improve each other (every step adds >= delta), so
  settling them in any order is exact: the same costs as the heap, with O(1) queue ops.
Parents are flat indices into the padded grid (-1 for the start / unreached).
"""
from __future__ import annotations

import numba
import numpy as np

SQRT2 = float(np.sqrt(2.0))
PAD_CODE = 254  # unused by cost_nav (0..252 valid, 255 unknown): marks the blocked border


@numba.njit(cache=True)
def _tables(Wp, ld, length_weighted):
    offs = np.array([-Wp - 1, -Wp, -Wp + 1, -1, 1, Wp - 1, Wp, Wp + 1], dtype=np.int64)
    ls = np.array([SQRT2, 1.0, SQRT2, 1.0, 1.0, SQRT2, 1.0, SQRT2])
    lc = ls.copy() if length_weighted else np.ones(8)
    return offs, ls * ld, lc


@numba.njit(cache=True)
def sweep_heap(code, Wp, lut, ld, length_weighted, s, g, use_heuristic, df, pf):
    """Dijkstra (or A* towards g with use_heuristic) on the padded flat grid `code`.

    g < 0: full sweep; else stop when g is settled. Returns the number of settled cells.
    """
    N = code.shape[0]
    offs, lds, lcs = _tables(Wp, ld, length_weighted)
    df[:] = np.inf
    pf[:] = -1
    # each cell is pushed at most once per neighbour that improves it: <= 8 N + 1 pushes,
    # so the heap never grows (re-allocating inside the loop costs numba 2-3x)
    cap = 8 * N + 1
    keys = np.empty(cap, dtype=np.float64)
    vals = np.empty(cap, dtype=np.int32)
    gi = g // Wp
    gj = g - gi * Wp
    df[s] = 0.0
    keys[0] = 0.0
    vals[0] = s
    n = 1
    settled = 0
    while n > 0:
        u = vals[0]
        ku = keys[0]
        n -= 1
        if n > 0:  # move the last leaf to the root and sift down
            key = keys[n]
            val = vals[n]
            k = 0
            while True:
                c = 2 * k + 1
                if c >= n:
                    break
                if c + 1 < n and keys[c + 1] < keys[c]:
                    c += 1
                if keys[c] >= key:
                    break
                keys[k] = keys[c]
                vals[k] = vals[c]
                k = c
            keys[k] = key
            vals[k] = val
        du = df[u]
        hu = 0.0
        if use_heuristic:
            ui = u // Wp
            adi = abs(ui - gi)
            adj = abs(u - ui * Wp - gj)
            lo = min(adi, adj)
            hu = ld * ((max(adi, adj) - lo) + SQRT2 * lo)
        if ku > du + hu:  # stale entry
            continue
        settled += 1
        if u == g:
            break
        for q in range(8):
            v = u + offs[q]
            av = lut[code[v]]
            if av < 0.0:
                continue
            nd = du + lds[q] + lcs[q] * av
            if nd < df[v]:
                df[v] = nd
                pf[v] = u
                key = nd
                if use_heuristic:
                    vi = v // Wp
                    adi = abs(vi - gi)
                    adj = abs(v - vi * Wp - gj)
                    lo = min(adi, adj)
                    key = nd + ld * ((max(adi, adj) - lo) + SQRT2 * lo)
                kk = n  # sift up
                while kk > 0:
                    p = (kk - 1) >> 1
                    if keys[p] <= key:
                        break
                    keys[kk] = keys[p]
                    vals[kk] = vals[p]
                    kk = p
                keys[kk] = key
                vals[kk] = v
                n += 1
    return settled


@numba.njit(cache=True)
def sweep_buckets(code, Wp, lut, ld, length_weighted, s, g, df, pf, targets):
    """Exact Dijkstra with a bucket queue of width = minimum step weight (requires ld > 0).

    g < 0: full sweep; else stop when g is settled. `targets` (flat indices; empty: none): also
    stop once all of them are settled, and leave the cells not settled by then at inf / -1
    (a settled cell's cost is final, a tentative one is not). Returns the number of settled cells.
    """
    N = code.shape[0]
    offs, lds, lcs = _tables(Wp, ld, length_weighted)
    amin = np.inf
    amax = 0.0
    for c in range(256):
        x = lut[c]
        if x >= 0.0:
            amin = min(amin, x)
            amax = max(amax, x)
    df[:] = np.inf
    pf[:] = -1
    if amin == np.inf:  # nothing traversable: only the start is reached
        df[s] = 0.0
        return 1
    # a[v] = lut[code[v]], set to -1 once v is settled: one load per neighbour tells blocked or
    # settled apart from open (a separate closed array and the code -> lut step cost ~15 %)
    a = np.empty(N)
    for c in range(N):
        a[c] = lut[code[c]]
    a[s] = 0.0  # the start is settled first and its own cost never charged, blocked or not
    delta = ld + amin  # cheapest step: straight (L = 1) into the cheapest cell, either mode
    wmax = SQRT2 * ld + (SQRT2 if length_weighted else 1.0) * amax
    nb = 1
    while nb < int(np.ceil(wmax / delta)) + 2:  # ring of buckets, power of two for masking
        nb *= 2
    mask = nb - 1
    head = np.full(nb, -1, dtype=np.int32)
    cap = 8 * N + 1  # pushes <= improvements <= 8 N + 1: no re-allocation in the loop
    entry = np.empty(2 * cap, dtype=np.int32)  # bucket lists: (cell, next entry) side by side
    df[s] = 0.0
    entry[0] = s
    entry[1] = -1
    head[0] = 0
    m = 1
    live = 1
    k = 0
    inv = 1.0 / delta
    settled = 0
    wanted = np.zeros(N, dtype=np.uint8)
    n_wanted = 0
    for t in targets:
        n_wanted += 1 - wanted[t]
        wanted[t] = 1
    while live > 0:
        b = k & mask
        while head[b] >= 0:
            e = head[b]
            u = entry[2 * e]
            head[b] = entry[2 * e + 1]
            live -= 1
            if a[u] < 0.0:  # settled already (blocked cells are never pushed)
                continue
            a[u] = -1.0
            settled += 1
            if u == g:
                return settled
            if wanted[u]:
                n_wanted -= 1
                if n_wanted == 0:
                    for c in range(N):
                        if a[c] >= 0.0:  # open, not settled (blocked ones are inf / -1 already)
                            df[c] = np.inf
                            pf[c] = -1
                    return settled
            du = df[u]
            for q in range(8):
                v = u + offs[q]
                av = a[v]
                if av < 0.0:
                    continue
                nd = du + lds[q] + lcs[q] * av
                if nd < df[v]:
                    df[v] = nd
                    pf[v] = u
                    kb = int(nd * inv)
                    if kb < k:  # float rounding at a bucket edge: keep it in the current one
                        kb = k
                    bb = kb & mask
                    entry[2 * m] = v
                    entry[2 * m + 1] = head[bb]
                    head[bb] = m
                    m += 1
                    live += 1
        k += 1
    return settled


@numba.njit(cache=True)
def trace_parents(pf, Wp, g):
    """Padded flat parent pointers -> unpadded cells (N, 2) (i, j) from the start to g."""
    count = 1
    u = g
    while pf[u] >= 0:
        u = pf[u]
        count += 1
        if count > pf.shape[0]:  # a cycle would be a bug: never loop forever
            raise RuntimeError("parent pointers contain a cycle")
    out = np.empty((count, 2), dtype=np.int64)
    u = g
    for k in range(count - 1, -1, -1):
        i = u // Wp
        out[k, 0] = i - 1
        out[k, 1] = u - i * Wp - 1
        u = pf[u]
    return out
