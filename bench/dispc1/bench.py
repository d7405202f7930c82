"""DispC1 mesh codec benchmark: throughput and quality, optimized vs reference strategy.

    .venv/bin/python bench/dispc1/bench.py [--quick] [--json out.json]

Quad grids of 32x32 and 96x96 (2048 / 18432 triangles) at levels 3, 4, 5 with smooth (sum of
sines), detail (smooth + fine sine + +-4 grain) and white-noise displacement; every run is
timed in this process, best of --repeat. The baseline is the `reference` strategy of the same
compressor (NVIDIA's encoder rule, byte-exact on the reference vectors), measured in the same
run. Throughput is micro-triangles per second of the whole mesh call (binding included).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from microbake import dispc1, grid

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
from common import timed, timed_pair  # noqa: E402


def quad_grid(n: int) -> np.ndarray:
    tris = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i
            tris += [(a, b, c), (a, c, d)]
    return np.array(tris, dtype=np.uint32)


def values_for(indices: np.ndarray, n: int, level: int, kind: str) -> np.ndarray:
    """UNORM11 values per micro-vertex as a function of its position: watertight input."""
    m = 1 << level
    uv = grid.bird_vertices_table(level).astype(np.int64)
    wgt = np.stack([m - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)  # (V, 3)
    corners = np.stack([indices % (n + 1), indices // (n + 1)], axis=-1).astype(np.int64)  # (T, 3, 2)
    pos = np.einsum("vk,tkc->tvc", wgt, corners)  # integer positions * m
    ipos = pos * (32 // m)  # on the level-5 lattice, for the noise hash
    x, y = pos[..., 0] / (m * n), pos[..., 1] / (m * n)  # 0..1 over the grid
    smooth = (
        1024
        + 500 * np.sin(2 * np.pi * (1.3 * x + 0.2)) * np.cos(2 * np.pi * 1.1 * y)
        + 250 * np.sin(2 * np.pi * (2.7 * x + 3.1 * y))
    )
    if kind == "smooth":
        v = smooth
    elif kind == "detail":
        grain = ((ipos[..., 0] * 92821 + ipos[..., 1] * 68917) % 9) - 4
        v = smooth + 60 * np.sin(2 * np.pi * 37 * x) * np.sin(2 * np.pi * 41 * y) + grain
    else:
        v = ((ipos[..., 0] * 73856093) ^ (ipos[..., 1] * 19349663)) % 2048
    return np.clip(np.rint(v), 0, 2047).astype(np.uint16).reshape(-1)


def run_case(n: int, level: int, kind: str, repeat: int) -> dict[str, Any]:
    indices = quad_grid(n)
    levels = np.full(len(indices), level)
    values = values_for(indices, n, level, kind)
    microtris = len(indices) * 4**level
    row: dict[str, Any] = {"grid": n, "triangles": len(indices), "level": level, "data": kind}

    def compress(strategy: str, threads: int) -> Any:
        return lambda: dispc1.compress_mesh(indices, levels, values, min_psnr=50, strategy=strategy, threads=threads)

    for strategy in ("reference", "optimized"):
        if strategy == "reference":
            t, out = timed(compress(strategy, 1), repeat)
            times = {1: t}
        else:  # one and two threads alternating (timed_pair)
            t1, t2, out = timed_pair(compress(strategy, 1), compress(strategy, 2), repeat)
            times = {1: t1, 2: t2}
        for threads, t in times.items():
            key = f"{strategy}_{threads}t"
            row[f"encode_{key}_mutri_s"] = microtris / t / 1e6
            if threads == 1:
                s = dispc1.stats(values, out.decoded, levels, len(out.data), out.block_formats)
                row[f"{strategy}_psnr"] = s["psnr"]
                row[f"{strategy}_max_error"] = s["max_error"]
                row[f"{strategy}_bytes_per_mutri"] = s["bytes_per_micro_triangle"]
                row[f"{strategy}_histogram"] = {h["name"]: h["count"] for h in s["histogram"]}
                row[f"{strategy}_edge_mismatches"] = out.edge_mismatches
            if strategy == "optimized" and threads == 1:
                d1, d2, _ = timed_pair(
                    *(
                        lambda th=dthreads, o=out: dispc1.decompress_mesh(
                            levels, o.data, o.byte_offsets, o.block_formats, threads=th
                        )
                        for dthreads in (1, 2)
                    ),
                    repeat,
                )
                row["decode_1t_mutri_s"], row["decode_2t_mutri_s"] = microtris / d1 / 1e6, microtris / d2 / 1e6
    row["encode_speedup_vs_reference"] = row["encode_optimized_1t_mutri_s"] / row["encode_reference_1t_mutri_s"]
    row["encode_two_thread_scaling"] = row["encode_optimized_2t_mutri_s"] / row["encode_optimized_1t_mutri_s"]
    return row


def mixed_levels(repeat: int) -> list[dict[str, Any]]:
    """Column bands of levels on a 16x16 grid: bytes and quality of both strategies, one gate."""
    rows = []
    for bands in ([3, 4, 5, 5, 4, 3], [3, 4, 5, 4], [4, 5]):
        indices = quad_grid(16)
        levels = np.array([bands[(t // 2) % 16 % len(bands)] for t in range(len(indices))])
        for kind in ("smooth", "detail", "noise"):
            per = {lv: values_for(indices, 16, lv, kind).reshape(len(indices), -1) for lv in set(levels.tolist())}
            values = np.concatenate([per[int(lv)][t] for t, lv in enumerate(levels)])
            row: dict[str, Any] = {"bands": bands, "data": kind, "min_psnr": 50}
            for strategy in ("reference", "optimized"):
                t, out = timed(
                    lambda s=strategy, i=indices, lv=levels, v=values: dispc1.compress_mesh(
                        i, lv, v, min_psnr=50, strategy=s
                    ),
                    repeat,
                )
                st = dispc1.stats(values, out.decoded, levels, len(out.data), out.block_formats)
                row[f"{strategy}_bytes"] = len(out.data)
                row[f"{strategy}_psnr"] = st["psnr"]
                row[f"{strategy}_max_error"] = st["max_error"]
                row[f"{strategy}_mutri_s"] = int((4**levels).sum()) / t / 1e6
            rows.append(row)
    return rows


def mesh_vectors(repeat: int) -> list[dict[str, Any]]:
    sys.path.insert(0, str(ROOT))
    from tests.native.dispc1_vectors import read_mesh

    rows = []
    for path in sorted((ROOT.parent / "shared" / "vectors" / "dispc1").glob("mesh_*.bin")):
        m = read_mesh(path)
        row: dict[str, Any] = {"vector": path.stem}
        for strategy in ("reference", "optimized"):
            _, out = timed(
                lambda s=strategy, mv=m: dispc1.compress_mesh(
                    mv.indices,
                    mv.levels,
                    mv.values,
                    value_offsets=mv.value_offsets,
                    layout="umajor",
                    min_psnr=mv.min_psnr,
                    lossless_boundary="even" if mv.lossless_edges else False,
                    strategy=s,
                ),
                repeat,
            )
            s = dispc1.stats(m.values, out.decoded, m.levels, len(out.data), out.block_formats)
            row[f"{strategy}_bytes"] = len(out.data)
            row[f"{strategy}_psnr"] = s["psnr"]
            row[f"{strategy}_same_bytes_as_nvidia"] = out.data == m.compressed
        row["nvidia_bytes"] = len(m.compressed)
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="32x32 only, one repeat")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    repeat = 1 if args.quick else args.repeat
    rows = []
    for n in (32,) if args.quick else (32, 96):
        for level in (3, 4, 5):
            for kind in ("smooth", "detail", "noise"):
                r = run_case(n, level, kind, repeat)
                rows.append(r)
                print(
                    f"{n}x{n} L{level} {kind:6}  encode M µtri/s: ref {r['encode_reference_1t_mutri_s']:7.1f}  "
                    f"opt {r['encode_optimized_1t_mutri_s']:7.1f} (x{r['encode_speedup_vs_reference']:.2f})  "
                    f"opt 2t {r['encode_optimized_2t_mutri_s']:7.1f} (x{r['encode_two_thread_scaling']:.2f})  "
                    f"decode 1t {r['decode_1t_mutri_s']:7.1f} 2t {r['decode_2t_mutri_s']:7.1f}  "
                    f"PSNR ref {r['reference_psnr'] or float('inf'):.2f} "
                    f"opt {r['optimized_psnr'] or float('inf'):.2f}  "
                    f"B/µtri ref {r['reference_bytes_per_mutri']:.4f} opt {r['optimized_bytes_per_mutri']:.4f}",
                    flush=True,
                )
    mixed = mixed_levels(repeat)
    for m in mixed:
        ref = f"{m['reference_bytes']} B {m['reference_psnr'] or float('inf'):.2f} dB max {m['reference_max_error']}"
        opt = f"{m['optimized_bytes']} B {m['optimized_psnr'] or float('inf'):.2f} dB max {m['optimized_max_error']}"
        print(f"16x16 levels {m['bands']} {m['data']:6}  reference {ref}  optimized {opt}", flush=True)
    vec = mesh_vectors(repeat)
    for v in vec:
        print(v)
    if args.json:
        args.json.write_text(json.dumps({"grids": rows, "mixed_levels": mixed, "vectors": vec}, indent=2))


if __name__ == "__main__":
    main()
