"""Service benchmark: OMM jobs on a real asset (GlassVaseFlowers), embedded vs Redis, and
where one job's time goes in the worker's pipeline.

    .venv/bin/python bench/service/bench.py [--jobs 40] [--clients 4] [--runs 7] [--json out.json]

Pipeline: the omm pipeline function in this process (no service), on the GlassVaseFlowers
glTF folder as a zip at level 6, 4-state (the README's walkthrough job), ``--runs`` times
after one warm-up; each stage is timed where the pipeline calls it: the bake
(``bake_asset``: reading the glTF and its texture, baking), the preview (rasterising it),
the PNG encode and write, the self-checks of the outputs (``gltf.check``, ``bary.validate``),
writing the outputs (``.glb``, ``.bary``, ``stats.json``) and unpacking the zip. I/O is the
unpacking, the PNG and the outputs; the rest of the job (the preview, the checks, stats,
moving files) is "outside the bake and I/O". Wall and CPU time (of the process) both: on a
shared machine the CPU times are the steadier ratios. The preview of the Python
loop it replaced is timed too, alternating with the native one, as the before figure.

Service: both topologies run as real local processes: the embedded default (`microbake
serve`: API + one supervised worker on the filesystem broker) and the Redis deployment (API +
two `microbake worker` processes on a redis-server of its own). Each job is the same
GlassVaseFlowers zip at level 6 with a different cutoff (so none is a cache hit). Per job:
submit -> succeeded latency; the API's share (POST /v1/jobs round trip, and latency minus the
worker's own bake time); then every job resubmitted (cached answers).
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from common import timed_pair  # noqa: E402

from microbake import bary, gltf, images, omm_assets  # noqa: E402
from microbake.api.models import normalise_params  # noqa: E402
from microbake.worker import pipeline  # noqa: E402
from tests.native.test_omm_preview import python_loop_preview  # noqa: E402
from tests.service.conftest import Service, free_port, upload  # noqa: E402

GVF = ROOT.parent / "shared" / "assets" / "omm" / "GlassVaseFlowers" / "glTF"
PARAMS = {"level": 6, "format": 4}


def gvf_zip(tmp: Path) -> Path:
    """The GlassVaseFlowers glTF folder as one zip, as the README's walkthrough uploads it."""
    path = tmp / "GlassVaseFlowers.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(GVF.iterdir()):
            z.write(f, f.name)
    return path


class Stages:
    """Wall and CPU time (of the process: the bake runs on a thread of its own) spent in named
    calls while installed (module attributes and methods wrapped)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._undo: list[tuple[Any, str, Any]] = []

    def wrap(self, owner: Any, attr: str, stage: str) -> None:
        real = getattr(owner, attr)

        def timed(*a: Any, **k: Any) -> Any:
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return real(*a, **k)
            finally:
                self.seconds[stage] = self.seconds.get(stage, 0.0) + time.perf_counter() - t0
                self.cpu[stage] = self.cpu.get(stage, 0.0) + time.process_time() - c0

        self._undo.append((owner, attr, real))
        setattr(owner, attr, timed)

    def remove(self) -> None:
        for owner, attr, real in reversed(self._undo):
            setattr(owner, attr, real)


def _shares(total: float, st: dict[str, float]) -> dict[str, float]:
    io = st["unpack"] + st["png"] + st["write_outputs"]
    return {"total": total, **st, "io": io, "outside": total - st["bake"] - io}


def pipeline_run(tmp: Path, zip_path: Path, runs: int) -> dict[str, Any]:
    """Median seconds per stage of the omm pipeline on GlassVaseFlowers (see the docstring)."""
    per_run: list[dict[str, float]] = []
    per_run_cpu: list[dict[str, float]] = []
    for k in range(runs + 1):
        work = tmp / f"job{k}"
        work.mkdir()
        src = work / "in.zip"
        shutil.copyfile(zip_path, src)
        stages = Stages()
        stages.wrap(pipeline, "_extract", "unpack")
        stages.wrap(Path, "rglob", "unpack")  # finding the .gltf among the unpacked files
        stages.wrap(omm_assets, "bake_asset", "bake")
        stages.wrap(omm_assets, "render_preview", "preview")
        stages.wrap(images, "save_png", "png")
        stages.wrap(gltf, "check", "checks")
        stages.wrap(bary, "validate", "checks")
        stages.wrap(omm_assets.AssetBake, "to_gltf", "write_outputs")
        stages.wrap(omm_assets.AssetBake, "to_bary", "write_outputs")
        stages.wrap(gltf.Document, "to_glb", "write_outputs")
        stages.wrap(json, "dumps", "write_outputs")  # stats.json
        try:
            t0, c0 = time.perf_counter(), time.process_time()
            pipeline.run_pipeline(
                "omm", {"mesh": src}, {"mesh": zip_path.name}, normalise_params("omm", PARAMS), work, lambda p, s: None
            )
            total, total_cpu = time.perf_counter() - t0, time.process_time() - c0
        finally:
            stages.remove()
        if k:  # the first run warms the caches up
            per_run.append(_shares(total, stages.seconds))
            per_run_cpu.append(_shares(total_cpu, stages.cpu))
        shutil.rmtree(work)

    def medians(rows: list[dict[str, float]]) -> dict[str, Any]:
        return {
            "median_s": {key: statistics.median(r[key] for r in rows) for key in rows[0]},
            "outside_share_of_job": statistics.median(r["outside"] / r["total"] for r in rows),
            "preview_over_bake": statistics.median(r["preview"] / r["bake"] for r in rows),
            "checks_over_bake": statistics.median(r["checks"] / r["bake"] for r in rows),
        }

    # before / after: the Python loop the preview replaced, alternating with the native one
    asset = omm_assets.bake_asset(GVF / "GlassVaseFlowers.gltf", level=PARAMS["level"])
    loop, native, _ = timed_pair(
        lambda: python_loop_preview(asset, 512), lambda: omm_assets.render_preview(asset, size=512), 3
    )
    wall = medians(per_run)
    return {
        "asset": "GlassVaseFlowers (zip), level 6, 4-state",
        "runs": runs,
        "wall": wall,
        "cpu": medians(per_run_cpu),
        "python_loop_preview_s": loop,
        "native_preview_s": native,
        "python_loop_preview_over_bake": loop / wall["median_s"]["bake"],
    }


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def run(svc: Service, jobs: int, clients: int, tmp: Path, zip_path: Path) -> dict[str, Any]:
    with svc.client() as c:
        mesh = upload(c, zip_path)["sha256"]
    bodies = [
        {"kind": "omm", "inputs": {"mesh": mesh}, "params": {**PARAMS, "cutoff": round(0.3 + 0.4 * i / jobs, 6)}}
        for i in range(jobs)
    ]

    def one(body: dict[str, Any]) -> dict[str, float]:
        with svc.client() as c:
            t0 = time.perf_counter()
            r = c.post("/v1/jobs", json=body)
            post = time.perf_counter() - t0
            job = r.json()
            while job["status"] not in ("succeeded", "failed"):
                time.sleep(0.01)
                job = c.get(f"/v1/jobs/{job['id']}").json()
            total = time.perf_counter() - t0
            assert job["status"] == "succeeded", job
            return {"post": post, "total": total, "bake": float(job["bake_seconds"] or 0.0)}

    t0 = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        res = list(pool.map(one, bodies))
    wall = time.perf_counter() - t0

    def cached(body: dict[str, Any]) -> float:
        with svc.client() as c:
            t = time.perf_counter()
            r = c.post("/v1/jobs", json=body)
            assert r.json()["cached"] is True
            return time.perf_counter() - t

    with ThreadPoolExecutor(clients) as pool:
        cached_t = list(pool.map(cached, bodies))
    totals = [r["total"] for r in res]
    posts = [r["post"] for r in res]
    overhead = [r["total"] - r["bake"] for r in res]
    ms = 1000.0
    return {
        "jobs": jobs,
        "clients": clients,
        "wall_s": wall,
        "throughput_jobs_s": jobs / wall,
        "latency_p50_ms": pct(totals, 0.5) * ms,
        "latency_p95_ms": pct(totals, 0.95) * ms,
        "post_p50_ms": pct(posts, 0.5) * ms,
        "post_p95_ms": pct(posts, 0.95) * ms,
        "bake_p50_ms": statistics.median(r["bake"] for r in res) * ms,
        "latency_minus_bake_p50_ms": pct(overhead, 0.5) * ms,
        "cached_p50_ms": pct(cached_t, 0.5) * ms,
        "cached_p95_ms": pct(cached_t, 0.95) * ms,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=40)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--runs", type=int, default=7, help="pipeline runs (after one warm-up)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        zip_path = gvf_zip(tmp)
        (tmp / "p").mkdir()
        p = out["pipeline"] = pipeline_run(tmp / "p", zip_path, args.runs)
        for clock in ("wall", "cpu"):
            c = p[clock]
            ms = {k: round(v * 1000, 1) for k, v in c["median_s"].items()}
            print(f"pipeline, {clock} (median of {args.runs}, ms): {ms}")
            print(
                f"  outside the bake and I/O {c['outside_share_of_job']:.1%} of the job; preview / bake"
                f" {c['preview_over_bake']:.1%}; checks / bake {c['checks_over_bake']:.1%}"
            )
        print(
            f"preview at 512: the Python loop {p['python_loop_preview_s'] * 1000:.0f} ms"
            f" ({p['python_loop_preview_over_bake']:.0%} of the bake), native {p['native_preview_s'] * 1000:.1f} ms"
        )
        (tmp / "e").mkdir()
        svc = Service(tmp / "e")
        try:
            out["embedded"] = run(svc, args.jobs, args.clients, tmp / "e", zip_path)
        finally:
            svc.stop()
        port = free_port()
        redis = subprocess.Popen(
            [shutil.which("redis-server") or "redis-server", "--port", str(port), "--save", "", "--appendonly", "no"],
            stdout=subprocess.DEVNULL,
        )
        time.sleep(0.5)
        (tmp / "r").mkdir()
        svc = Service(tmp / "r", env={"MICROBAKE_BROKER_URL": f"redis://127.0.0.1:{port}/0"}, workers=2)
        try:
            out["redis_two_workers"] = run(svc, args.jobs, args.clients, tmp / "r", zip_path)
        finally:
            svc.stop()
            redis.terminate()
    for name, r in out.items():
        if name == "pipeline":
            continue
        print(
            f"{name:18s} {r['throughput_jobs_s']:6.1f} jobs/s  latency p50 {r['latency_p50_ms']:7.1f} ms "
            f"p95 {r['latency_p95_ms']:7.1f} ms  POST p50 {r['post_p50_ms']:5.1f} ms  "
            f"latency-bake p50 {r['latency_minus_bake_p50_ms']:6.1f} ms  bake p50 {r['bake_p50_ms']:5.1f} ms  "
            f"cached p50 {r['cached_p50_ms']:5.1f} ms p95 {r['cached_p95_ms']:5.1f} ms"
        )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
