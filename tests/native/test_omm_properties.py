"""Every known state the baker claims holds exactly, checked by an independent oracle.

The oracle clips each micro-triangle (closed, degenerate ones included) against every texel
cell it can reach (Sutherland-Hodgman) and takes the sampled alpha's extremes over each
piece: nearest - the cell's texel; bilinear - the piece's corners and each side's
stationary point of the cell's bilinear patch. It shares no code with the baker's exact
test (edge crossings, centres inside, single-cell shortcut, pyramids).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from microbake import omm

from .omm_vectors import micro_uvs

MODES = list(omm.ADDRESS_MODES)
EPS = 1e-9


def address(i: int, n: int, mode: str) -> int | None:
    if mode == "wrap":
        return i % n
    if mode == "clamp":
        return min(max(i, 0), n - 1)
    if mode == "border":
        return i if 0 <= i < n else None
    if mode == "mirror":
        k = i % (2 * n)
        return k if k < n else 2 * n - 1 - k
    k = -i - 1 if i < 0 else i  # mirror-once
    return min(k, n - 1)


def texel(alpha, i, j, mu, mv, border):
    x, y = address(i, alpha.shape[1], mu), address(j, alpha.shape[0], mv)
    return border if x is None or y is None else float(alpha[y, x])


def clip(poly, x0, x1, y0, y1):
    def cut(pts, inside, inter):
        out = []
        for k in range(len(pts)):
            p, q = pts[k - 1], pts[k]
            if inside(q):
                if not inside(p):
                    out.append(inter(p, q))
                out.append(q)
            elif inside(p):
                out.append(inter(p, q))
        return out

    def ix(p, q, x):
        t = (x - p[0]) / (q[0] - p[0])
        return (x, p[1] + t * (q[1] - p[1]))

    def iy(p, q, y):
        t = (y - p[1]) / (q[1] - p[1])
        return (p[0] + t * (q[0] - p[0]), y)

    pts = list(poly)
    for inside, inter in (
        (lambda p: p[0] >= x0, lambda p, q: ix(p, q, x0)),
        (lambda p: p[0] <= x1, lambda p, q: ix(p, q, x1)),
        (lambda p: p[1] >= y0, lambda p, q: iy(p, q, y0)),
        (lambda p: p[1] <= y1, lambda p, q: iy(p, q, y1)),
    ):
        if not pts:
            return []
        pts = cut(pts, inside, inter)
    return pts


def oracle(tri_uv, alpha, filt, mu, mv, border):
    h, w = alpha.shape
    p = [(float(u) * w, float(v) * h) for u, v in tri_uv]
    xs, ys = [q[0] for q in p], [q[1] for q in p]
    lo, hi = math.inf, -math.inf
    if filt == "nearest":
        for j in range(math.floor(min(ys)) - 1, math.floor(max(ys)) + 1):
            for i in range(math.floor(min(xs)) - 1, math.floor(max(xs)) + 1):
                if clip(p, i, i + 1, j, j + 1):
                    a = texel(alpha, i, j, mu, mv, border)
                    lo, hi = min(lo, a), max(hi, a)
        return lo, hi
    for j in range(math.floor(min(ys) - 0.5) - 1, math.floor(max(ys) - 0.5) + 1):
        for i in range(math.floor(min(xs) - 0.5) - 1, math.floor(max(xs) - 0.5) + 1):
            piece = clip(p, i + 0.5, i + 1.5, j + 0.5, j + 1.5)
            if not piece:
                continue
            t00, t10 = texel(alpha, i, j, mu, mv, border), texel(alpha, i + 1, j, mu, mv, border)
            t01, t11 = texel(alpha, i, j + 1, mu, mv, border), texel(alpha, i + 1, j + 1, mu, mv, border)

            def f(x, y, t00=t00, t10=t10, t01=t01, t11=t11, i=i, j=j):
                fx, fy = x - i - 0.5, y - j - 0.5
                return (t00 * (1 - fx) + t10 * fx) * (1 - fy) + (t01 * (1 - fx) + t11 * fx) * fy

            for k in range(len(piece)):
                a, b = piece[k - 1], piece[k]
                lo, hi = min(lo, f(*b)), max(hi, f(*b))
                # stationary point of the quadratic along a -> b, from three samples
                f0, fm, f1 = f(*a), f((a[0] + b[0]) / 2, (a[1] + b[1]) / 2), f(*b)
                g = 2 * (f0 + f1 - 2 * fm)
                if g != 0:
                    s = -(f1 - f0 - g) / (2 * g)
                    if 0 < s < 1:
                        v = f(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
                        lo, hi = min(lo, v), max(hi, v)
    return lo, hi


coord = st.floats(-2.0, 3.0, allow_nan=False)
point = st.tuples(coord, coord)


@st.composite
def triangle(draw):
    kind = draw(st.sampled_from(["any", "any", "small", "segment", "antidiagonal", "point"]))
    a = draw(point)
    if kind == "any":
        return [a, draw(point), draw(point)]
    if kind == "small":
        d = [draw(st.floats(-0.3, 0.3)) for _ in range(4)]
        return [a, (a[0] + d[0], a[1] + d[1]), (a[0] + d[2], a[1] + d[3])]
    if kind == "segment":
        b, t = draw(point), draw(st.floats(0, 1))
        return [a, b, (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))]
    if kind == "antidiagonal":
        d = draw(st.floats(0.05, 1.0))
        return [a, (a[0] + d, a[1] - d), (a[0] + d / 2, a[1] - d / 2)]
    return [a, a, a]


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    size=st.tuples(st.integers(1, 6), st.integers(1, 6)),
    tris=st.lists(triangle(), min_size=1, max_size=3),
    level=st.integers(0, 4),
    filt=st.sampled_from(["linear", "nearest"]),
    modes=st.tuples(st.sampled_from(MODES), st.sampled_from(MODES)),
    compare=st.sampled_from(["gt", "ge"]),
    opaque_above=st.booleans(),
    cutoff=st.floats(0.2, 0.8),
)
def test_claimed_states_hold(seed, size, tris, level, filt, modes, compare, opaque_above, cutoff):
    rng = np.random.default_rng(seed)
    alpha = rng.random((size[1], size[0]), dtype=np.float32)
    texture = seed % 3
    if texture == 1:
        alpha = (alpha > 0.5).astype(np.float32)  # hard edges
    elif texture == 2:  # a gentle slope through the cutoff: thin ranges that straddle it
        alpha = (cutoff + 0.04 * (alpha - 0.5)).astype(np.float32)
    border = float(rng.random())
    uvs = np.array([p for t in tris for p in t], dtype=np.float32)
    idx = np.arange(len(uvs), dtype=np.uint32).reshape(-1, 3)
    b = omm.bake(
        idx,
        uvs,
        alpha,
        level=level,
        cutoff=cutoff,
        compare=compare,
        opaque_above=opaque_above,
        filter=filt,
        address=modes,
        border_alpha=border,
        promotion="force-opaque",
        special_indices=bool(seed & 1),
        dedup=bool(seed & 2),
    )
    mus = micro_uvs(uvs, idx, level)
    exact_lo, exact_hi = omm.alpha_ranges(mus.reshape(-1, 3, 2), alpha, filter=filt, address=modes, border_alpha=border)
    k = 0
    for t in range(len(idx)):
        states = b.states(t)
        for m in range(4**level):
            lo, hi = oracle(mus[t, m], alpha, filt, modes[0], modes[1], border)
            assert abs(lo - exact_lo[k]) < 1e-6 and abs(hi - exact_hi[k]) < 1e-6, (mus[t, m], lo, hi, exact_lo[k])
            k += 1
            s = int(states[m])
            if s >= 2:
                continue
            above_all = lo > cutoff + EPS if compare == "gt" else lo >= cutoff + EPS
            below_all = hi <= cutoff - EPS if compare == "gt" else hi < cutoff - EPS
            opaque_side, other_side = (above_all, below_all) if opaque_above else (below_all, above_all)
            # a claimed state must hold everywhere (up to the oracle's rounding)
            if s == 1:
                assert opaque_side or (not other_side and _near(lo, hi, cutoff)), (t, m, lo, hi)
            else:
                assert other_side or (not opaque_side and _near(lo, hi, cutoff)), (t, m, lo, hi)


def _near(lo: float, hi: float, cutoff: float) -> bool:
    return abs(lo - cutoff) < 1e-6 or abs(hi - cutoff) < 1e-6


def test_nan_uvs_are_fully_unknown_opaque():
    uvs = np.array([[0, 0], [1, 0], [np.nan, 1], [0, 0], [1, 0], [0, 1]], np.float32)
    b = omm.bake(np.arange(6).reshape(2, 3), uvs, np.ones((4, 4), np.float32), level=2)
    assert b.indices[0] == -4 and b.nonfinite_triangles == 1
    assert b.indices[1] == -2  # all opaque


def test_uniform_texture_gives_special_indices_or_blocks():
    uvs = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    idx = np.arange(3).reshape(1, 3)
    assert omm.bake(idx, uvs, np.zeros((8, 8)), level=3).indices[0] == -1
    off = omm.bake(idx, uvs, np.zeros((8, 8)), level=3, special_indices=False)
    assert off.indices[0] == 0 and off.omm_count == 1 and set(off.states(0)) == {0}
