"""Every known state the baker claims holds exactly, checked by an independent oracle.

The oracle clips each micro-triangle (closed, degenerate ones included) against every texel
cell it can reach (Sutherland-Hodgman) and takes the sampled alpha's extremes over each
piece: nearest - the cell's texel; bilinear - the piece's corners and each side's
stationary point of the cell's bilinear patch. It shares no code with the baker's exact
test (edge crossings, centres inside, single-cell shortcut, pyramids).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from microbake import grid, omm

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
    # exact (rational) clipping: a rounded intersection can touch a cell the triangle misses
    p = [(Fraction(float(u)) * w, Fraction(float(v)) * h) for u, v in tri_uv]
    half = Fraction(1, 2)
    xs, ys = [q[0] for q in p], [q[1] for q in p]
    lo, hi = math.inf, -math.inf
    if filt == "nearest":
        for j in range(math.floor(min(ys)) - 1, math.floor(max(ys)) + 1):
            for i in range(math.floor(min(xs)) - 1, math.floor(max(xs)) + 1):
                if clip(p, i, i + 1, j, j + 1):
                    a = texel(alpha, i, j, mu, mv, border)
                    lo, hi = min(lo, a), max(hi, a)
        return lo, hi
    for j in range(math.floor(min(ys) - half) - 1, math.floor(max(ys) - half) + 1):
        for i in range(math.floor(min(xs) - half) - 1, math.floor(max(xs) - half) + 1):
            piece = clip(p, i + half, i + 1 + half, j + half, j + 1 + half)
            if not piece:
                continue
            t00, t10 = texel(alpha, i, j, mu, mv, border), texel(alpha, i + 1, j, mu, mv, border)
            t01, t11 = texel(alpha, i, j + 1, mu, mv, border), texel(alpha, i + 1, j + 1, mu, mv, border)

            def f(x, y, t00=t00, t10=t10, t01=t01, t11=t11, i=i, j=j):
                fx, fy = float(x - i - half), float(y - j - half)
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
# found by CI: a subnormal v; a rounded clip once put a point on the row the triangle misses
@example(
    seed=0,
    size=(1, 2),
    tris=[[(0.0, 0.0), (0.0, 1.175494351e-38), (1.0, 1.0)]],
    level=2,
    filt="nearest",
    modes=("wrap", "wrap"),
    compare="gt",
    opaque_above=False,
    cutoff=0.5,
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


# ---- exact ties (UNORM8): the sampled alpha equals the cutoff exactly somewhere ----------

# issue 10 (6): bilinear alpha at texel-space (2, 2) is (231 + 25 + 224 + 30) / 1020 = 0.5
# exactly, the triangle's minimum; everywhere else it is above.
TIE_ALPHA = np.array([[255, 231, 25, 0], [255, 231, 25, 0], [255, 224, 30, 0], [255, 224, 30, 0]], np.uint8)
TIE_UVS = np.array([[0.5, 0.5], [0.25, 0.5], [0.25, 0.75]], np.float32)


def _tie_bake(alpha, compare):
    return omm.bake(
        np.array([[0, 1, 2]]), TIE_UVS, alpha, level=0, format=4, compare=compare, address="clamp", filter="linear"
    )


def test_exact_tie_minimum_under_gt_is_unknown():
    # "gt": the point at the cutoff is transparent, the rest opaque: unknown-opaque
    assert _tie_bake(TIE_ALPHA, "gt").indices.tolist() == [-4]
    # "ge": every point is opaque, the tie included
    assert _tie_bake(TIE_ALPHA, "ge").indices.tolist() == [-2]
    lo, hi = omm.alpha_ranges(TIE_UVS[None], TIE_ALPHA, address="clamp")
    assert lo[0] == 0.5 and hi[0] > 0.5


def test_exact_tie_maximum_under_ge_is_unknown():
    inverted = (255 - TIE_ALPHA).astype(np.uint8)  # the tie is now the maximum: 0.5 exactly
    assert _tie_bake(inverted, "gt").indices.tolist() == [-1]  # nowhere above: transparent
    assert _tie_bake(inverted, "ge").indices.tolist() == [-4]  # opaque at one point only
    lo, hi = omm.alpha_ranges(TIE_UVS[None], inverted, address="clamp")
    assert hi[0] == 0.5 and lo[0] < 0.5


def _random_ties(rng, count):
    """(count, 4) random bytes with every row summing to 510 (bilinear mean exactly 0.5)."""
    rows = np.zeros((0, 4), np.int64)
    while len(rows) < count:
        abc = rng.integers(0, 256, (2 * count, 3))
        d = 510 - abc.sum(axis=1)
        ok = (d >= 0) & (d <= 255)
        rows = np.concatenate([rows, np.column_stack([abc[ok], d[ok]])])
    return rows[:count]


def test_random_exact_ties_are_exact():
    """65,536 random 4-tap ties, each at the shared corner of its own 2 x 2 block: the range
    of the point is exactly the cutoff, so "gt" calls it transparent and "ge" opaque."""
    rng = np.random.default_rng(10)
    n = 256  # blocks per side
    taps = _random_ties(rng, n * n).reshape(n, n, 2, 2)
    alpha = taps.transpose(0, 2, 1, 3).reshape(2 * n, 2 * n).astype(np.uint8)
    by, bx = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    centre = np.stack([(2 * bx + 1) / (2 * n), (2 * by + 1) / (2 * n)], axis=-1).reshape(-1, 2)
    lo, hi = omm.alpha_ranges(np.repeat(centre[:, None, :], 3, axis=1), alpha, address="clamp")
    assert np.all(lo == 0.5) and np.all(hi == 0.5)
    uvs = np.repeat(centre, 3, axis=0).astype(np.float32)  # point triangles
    idx = np.arange(len(uvs)).reshape(-1, 3)
    gt = omm.bake(idx, uvs, alpha, level=0, compare="gt", address="clamp", filter="linear")
    ge = omm.bake(idx, uvs, alpha, level=0, compare="ge", address="clamp", filter="linear")
    assert np.all(gt.indices == -1) and np.all(ge.indices == -2)


def _exact_value(alpha):
    def value(i, j, mu, mv):
        x, y = address(i, alpha.shape[1], mu), address(j, alpha.shape[0], mv)
        if x is None or y is None:
            return Fraction(0)
        return Fraction(int(alpha[y, x]), 255) if alpha.dtype == np.uint8 else Fraction(float(alpha[y, x]))

    return value


def exact_oracle(tri, alpha, filt, mu, mv):
    """The oracle above in rational arithmetic: the exact range over the closed triangle."""
    h, w = alpha.shape
    value = _exact_value(alpha)
    p = [(u * w, v * h) for u, v in tri]
    xs, ys = [q[0] for q in p], [q[1] for q in p]
    lo = hi = None

    def take(a):
        nonlocal lo, hi
        lo = a if lo is None else min(lo, a)
        hi = a if hi is None else max(hi, a)

    if filt == "nearest":
        for j in range(math.floor(min(ys)) - 1, math.floor(max(ys)) + 1):
            for i in range(math.floor(min(xs)) - 1, math.floor(max(xs)) + 1):
                if clip(p, i, i + 1, j, j + 1):
                    take(value(i, j, mu, mv))
        return lo, hi
    half = Fraction(1, 2)
    for j in range(math.floor(min(ys) - half) - 1, math.floor(max(ys) - half) + 1):
        for i in range(math.floor(min(xs) - half) - 1, math.floor(max(xs) - half) + 1):
            piece = clip(p, i + half, i + 1 + half, j + half, j + 1 + half)
            if not piece:
                continue
            t00, t10 = value(i, j, mu, mv), value(i + 1, j, mu, mv)
            t01, t11 = value(i, j + 1, mu, mv), value(i + 1, j + 1, mu, mv)

            def f(x, y, t00=t00, t10=t10, t01=t01, t11=t11, i=i, j=j):
                fx, fy = x - i - half, y - j - half
                return (t00 * (1 - fx) + t10 * fx) * (1 - fy) + (t01 * (1 - fx) + t11 * fx) * fy

            for k in range(len(piece)):
                a, b = piece[k - 1], piece[k]
                take(f(*b))
                f0, fm, f1 = f(*a), f((a[0] + b[0]) / 2, (a[1] + b[1]) / 2), f(*b)
                g = 2 * (f0 + f1 - 2 * fm)
                if g != 0:
                    s = -(f1 - f0 - g) / (2 * g)
                    if 0 < s < 1:
                        take(f(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])))
    return lo, hi


# UVs on quarter-texel positions of a 4-texel-wide image, bytes that make ties likely
quarter = st.integers(-8, 36).map(lambda k: k / 16)  # footprints up to 11 texels: the pyramid walk too
tie_bytes = st.sampled_from([0, 25, 31, 64, 127, 128, 191, 224, 230, 255])  # pairs summing to 255


@settings(max_examples=150, deadline=None)
@given(
    alpha=st.lists(tie_bytes, min_size=16, max_size=16),
    tris=st.lists(st.lists(st.tuples(quarter, quarter), min_size=3, max_size=3), min_size=1, max_size=2),
    level=st.integers(0, 2),
    filt=st.sampled_from(["linear", "linear", "nearest"]),
    modes=st.tuples(st.sampled_from(MODES), st.sampled_from(MODES)),
    compare=st.sampled_from(["gt", "ge"]),
    opaque_above=st.booleans(),
    cutoff=st.sampled_from([0.5, 0.25, 0.75, 0.375]),
)
def test_claimed_states_hold_exactly_at_ties(alpha, tris, level, filt, modes, compare, opaque_above, cutoff):
    """UNORM8 and dyadic UVs: every claimed state checked in exact rational arithmetic (no
    tolerance): a known state holds at every point, a point at the cutoff included."""
    a = np.array(alpha, np.uint8).reshape(4, 4)
    uvs = np.array([p for t in tris for p in t], dtype=np.float32)
    idx = np.arange(len(uvs), dtype=np.uint32).reshape(-1, 3)
    b = omm.bake(
        idx,
        uvs,
        a,
        level=level,
        cutoff=cutoff,
        compare=compare,
        opaque_above=opaque_above,
        filter=filt,
        address=modes,
        promotion="force-opaque",
    )
    _check_exactly(b, uvs, idx, a, level, filt, modes, compare, opaque_above, cutoff)


def _check_exactly(b, uvs, idx, a, level, filt, modes, compare, opaque_above, cutoff):
    """Every state `b` claims, checked with exact_oracle over the exact micro-triangles."""
    c = Fraction(cutoff)
    n = 1 << level
    tab = grid.bird_triangles_table(level).reshape(-1, 7)
    for t in range(len(idx)):
        corners = [tuple(Fraction(float(x)) for x in uvs[k]) for k in idx[t]]
        states = b.states(t)
        for m in range(4**level):
            tri = []
            for k in range(3):
                u, v = int(tab[m, 2 * k]), int(tab[m, 2 * k + 1])
                tri.append(
                    tuple((((n - u - v) * corners[0][d]) + u * corners[1][d] + v * corners[2][d]) / n for d in (0, 1))
                )
            lo, hi = exact_oracle(tri, a, filt, modes[0], modes[1])
            s = int(states[m])
            if s >= 2:
                continue
            above_all = lo > c if compare == "gt" else lo >= c
            below_all = hi <= c if compare == "gt" else hi < c
            opaque_side, other_side = (above_all, below_all) if opaque_above else (below_all, above_all)
            assert opaque_side if s == 1 else other_side, (t, m, tri, lo, hi, s)


# Over images of more than 64 x 64 texels the baker ends most nodes from its per-cell bit
# maps (each bilinear cell's four texels all above the cutoff, or all not; built per tile of
# 64 x 64 cells). Blocks of 4 x 4 equal texels (many uniform cells) with values at the cutoff and
# on both sides (ties in float, and UNORM8 bytes whose pairs sum to 255), quarter-texel
# UVs near the image's edges and the tiles' seams: every claimed state checked exactly.
@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    as_bytes=st.booleans(),
    tris=st.lists(
        st.lists(st.tuples(st.integers(-6, 14), st.integers(-6, 14)), min_size=3, max_size=3), min_size=1, max_size=2
    ),
    origin=st.sampled_from([(0, 0), (60, 61), (125, 3), (2, 126), (61, 127)]),
    level=st.integers(0, 2),
    modes=st.tuples(st.sampled_from(MODES), st.sampled_from(MODES)),
    compare=st.sampled_from(["gt", "ge"]),
    opaque_above=st.booleans(),
    cutoff=st.sampled_from([0.5, 0.25, 0.375]),
)
def test_claimed_states_hold_exactly_over_cell_maps(
    seed, as_bytes, tris, origin, level, modes, compare, opaque_above, cutoff
):
    w, h = 131, 134
    rng = np.random.default_rng(seed)
    if as_bytes:
        values = np.array([0, 64, 127, 128, 191, 255], np.uint8)
    else:
        values = np.array([0.0, cutoff - 0.125, cutoff, cutoff, cutoff, cutoff + 0.125, 1.0], np.float32)
    blocks = rng.integers(0, len(values), size=(h // 4 + 1, w // 4 + 1))
    a = np.kron(values[blocks], np.ones((4, 4), values.dtype))[:h, :w].copy()
    uvs = np.array([((origin[0] + x / 4) / w, (origin[1] + y / 4) / h) for t in tris for x, y in t], dtype=np.float32)
    idx = np.arange(len(uvs), dtype=np.uint32).reshape(-1, 3)
    b = omm.bake(
        idx,
        uvs,
        a,
        level=level,
        cutoff=cutoff,
        compare=compare,
        opaque_above=opaque_above,
        filter="linear",
        address=modes,
        promotion="force-opaque",
    )
    _check_exactly(b, uvs, idx, a, level, "linear", modes, compare, opaque_above, cutoff)
