"""Opacity micromap baker benchmark: the issue's cases, one and two threads.

    .venv/bin/python bench/omm/bench.py [--repeat 3] [--json out.json] [--quick] [--no-brute-force]

Cases: the 2-triangle AlphaBlendModeTest vector and synth200 (a 200-triangle jittered grid
over the synth10k texture, 1024^2) at levels 4, 6, 8 - small calls, where a fixed cost per
call shows; the shared synth10k vector at levels 4, 6, 8 (2- and 4-state); one large
triangle (UV (0,0), (1,0), (0,1)) over the GlassVaseFlowers leaf texture at levels 8..12;
the GlassVaseFlowers leaves at 4-state L4, L6 and L8; the GlassVaseFlowers asset with
--auto (glTF and PNG loading included). Timings are best of --repeat, whole `omm.bake`
calls.

Baseline measured in the same run: the exact per-micro-triangle test with no hierarchy
(`omm.alpha_ranges` over every micro-triangle, one thread: the cost of exactness without
following the contour), where it finishes in reasonable time. NVIDIA's and meshoptimizer's
numbers are the issue's, measured on this machine class.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from common import timed_pair  # noqa: E402

from microbake import omm, omm_assets  # noqa: E402
from tests.native.omm_vectors import load_case, micro_uvs  # noqa: E402

GVF = ROOT.parent / "shared" / "assets" / "omm" / "GlassVaseFlowers" / "glTF" / "GlassVaseFlowers.gltf"


def brute_force(uvs: np.ndarray, tri: np.ndarray, alpha: np.ndarray, level: int) -> float:
    """Seconds for the exact test on every micro-triangle (the native call only)."""
    total = 0.0
    per = max(1, (1 << 20) // 4**level)
    for k in range(0, len(tri), per):
        mus = micro_uvs(uvs, tri[k : k + per], level).reshape(-1, 3, 2)
        t0 = time.perf_counter()
        omm.alpha_ranges(mus, alpha)
        total += time.perf_counter() - t0
    return total


def bake_row(name: str, uvs, tri, alpha, level: int, fmt: int, repeat: int, baseline: bool) -> dict[str, Any]:
    row: dict[str, Any] = {"case": name, "level": level, "format": fmt, "triangles": len(tri)}
    row["micro_triangles"] = len(tri) * 4**level
    row["bake_1t_s"], row["bake_2t_s"], b = timed_pair(
        *(lambda th=threads: omm.bake(tri, uvs, alpha, level=level, format=fmt, threads=th) for threads in (1, 2)),
        repeat,
    )
    s = b.stats()
    row.update(known_coverage=s["known_coverage"], omm_count=s["omm_count"], array_bytes=s["array_bytes"])
    row["two_thread_scaling"] = row["bake_1t_s"] / row["bake_2t_s"]
    if baseline:
        row["brute_force_1t_s"] = brute_force(uvs, tri, alpha, level)
        row["speedup_vs_brute_force"] = row["brute_force_1t_s"] / row["bake_1t_s"]
    return row


def synth200() -> tuple[np.ndarray, np.ndarray]:
    """(uvs, triangles): a 10 x 10 quad grid over the UV square, inner vertices jittered by up
    to 0.3 of a cell (fixed seed), two triangles per quad."""
    n = 10
    rng = np.random.default_rng(200)
    g = np.stack(np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="xy"), axis=-1).astype(np.float64)
    inner = (g > 0) & (g < n)
    g = g + np.where(inner, rng.uniform(-0.3, 0.3, g.shape), 0.0)
    uvs = (g / n).reshape(-1, 2).astype(np.float32)
    tri = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i
            tri += [(a, b, c), (a, c, d)]
    return uvs, np.array(tri, np.uint32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--quick", action="store_true", help="fewer cases (a smoke run)")
    ap.add_argument("--no-brute-force", action="store_true", help="skip the brute-force baseline rows")
    args = ap.parse_args()
    brute = not args.no_brute_force
    rows: list[dict[str, Any]] = []
    synth = load_case("synth10k")
    two = load_case("AlphaBlendModeTest")
    s200_uvs, s200_tri = synth200()
    for level in (4, 6, 8):
        rows.append(
            bake_row("2 triangles (AlphaBlendModeTest)", two.uvs, two.indices, two.alpha, level, 4, args.repeat, False)
        )
        rows.append(bake_row("synth200", s200_uvs, s200_tri, synth.alpha, level, 4, args.repeat, False))
    for level in (4, 6) if args.quick else (4, 6, 8):
        for fmt in (2, 4):
            rows.append(
                bake_row(
                    "synth10k",
                    synth.uvs,
                    synth.indices,
                    synth.alpha,
                    level,
                    fmt,
                    args.repeat,
                    baseline=brute and fmt == 4 and level <= 6,
                )
            )
    gvf = load_case("GlassVaseFlowers")
    for level in (4, 6, 8):
        rows.append(
            bake_row(
                "GlassVaseFlowers leaves",
                gvf.uvs,
                gvf.indices,
                gvf.alpha,
                level,
                4,
                args.repeat,
                baseline=brute and level == 6,
            )
        )
    one = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    for level in (8, 9) if args.quick else (8, 9, 10, 11, 12):
        rows.append(
            bake_row(
                "one leaf triangle",
                one,
                np.array([[0, 1, 2]], np.uint32),
                gvf.alpha,
                level,
                4,
                args.repeat,
                baseline=brute and level <= 10,
            )
        )
    t1, t2, a = timed_pair(
        *(lambda th=threads: omm_assets.bake_asset(GVF, auto=True, threads=th) for threads in (1, 2)), args.repeat
    )
    asset_row: dict[str, Any] = {"case": "GlassVaseFlowers asset --auto", "level": "auto", "format": 4}
    s = a.stats()
    asset_row.update(
        triangles=s["triangles"],
        omm_count=s["omm_count"],
        array_bytes=s["array_bytes"],
        known_coverage=s["known_coverage"],
        levels=a.primitives[0].bake.stats()["levels"],
        bake_1t_s=t1,
        bake_2t_s=t2,
    )
    asset_row["two_thread_scaling"] = asset_row["bake_1t_s"] / asset_row["bake_2t_s"]
    rows.append(asset_row)
    # the same bake without the loading (glTF parse, PNG decode): what the baker scales
    p = a.primitives[0]
    only: dict[str, Any] = {
        "case": "GlassVaseFlowers --auto, bake only",
        "level": "auto",
        "format": 4,
        "triangles": len(p.indices),
        "known_coverage": asset_row["known_coverage"],
    }
    only["bake_1t_s"], only["bake_2t_s"], _ = timed_pair(
        *(
            lambda th=threads: omm.bake(p.indices, p.uvs, gvf.alpha, level=p.bake.levels, compare="ge", threads=th)
            for threads in (1, 2)
        ),
        args.repeat,
    )
    only["two_thread_scaling"] = only["bake_1t_s"] / only["bake_2t_s"]
    rows.append(only)
    for r in rows:
        base = (
            f"  brute force {r['brute_force_1t_s']:.3f} s ({r['speedup_vs_brute_force']:.0f}x)"
            if "brute_force_1t_s" in r
            else ""
        )
        print(
            f"{r['case']:30s} L{r['level']!s:4s} {r['format']}-state  1t {r['bake_1t_s'] * 1000:9.1f} ms  "
            f"2t {r['bake_2t_s'] * 1000:9.1f} ms ({r['two_thread_scaling']:.2f}x)  "
            f"known {100 * r['known_coverage']:.3f} %" + base
        )
    if args.json:
        args.json.write_text(json.dumps({"rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
