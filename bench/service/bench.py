"""Service benchmark: 200 small OMM jobs from 8 concurrent clients, embedded vs Redis.

    .venv/bin/python bench/service/bench.py [--jobs 200] [--clients 8] [--json out.json]

Both topologies run as real local processes: the embedded default (`microbake serve`: API +
one supervised worker on the filesystem broker) and the Redis deployment (API + two
`microbake worker` processes on a redis-server of its own). Each job is an OBJ quad over a
256x256 texture, baked at level 6 with a different cutoff (so none is a cache hit). Per
job: submit -> succeeded latency; the API's share (POST /v1/jobs round trip, and latency
minus the worker's own bake time); then every job resubmitted (cached answers).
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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from microbake import images  # noqa: E402
from tests.service.conftest import Service, free_port, upload  # noqa: E402


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def run(svc: Service, jobs: int, clients: int, tmp: Path) -> dict[str, Any]:
    (tmp / "quad.obj").write_text("vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 1/2 1/3\nf 1/1 1/3 1/4\n")
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:256, 0:256]
    a = (255 * (0.5 + 0.5 * np.sin(xx / 9.0) * np.cos(yy / 13.0)) + rng.normal(0, 3, (256, 256))).clip(0, 255)
    images.save_png(tmp / "tex.png", np.dstack([np.zeros((256, 256, 3), np.uint8), a.astype(np.uint8)]))
    with svc.client() as c:
        mesh, tex = upload(c, tmp / "quad.obj")["sha256"], upload(c, tmp / "tex.png")["sha256"]
    bodies = [
        {
            "kind": "omm",
            "inputs": {"mesh": mesh, "texture": tex},
            "params": {"level": 6, "cutoff": round(0.3 + 0.4 * i / jobs, 6)},
        }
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
    ap.add_argument("--jobs", type=int, default=200)
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        (tmp / "e").mkdir()
        svc = Service(tmp / "e")
        try:
            out["embedded"] = run(svc, args.jobs, args.clients, tmp / "e")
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
            out["redis_two_workers"] = run(svc, args.jobs, args.clients, tmp / "r")
        finally:
            svc.stop()
            redis.terminate()
    for name, r in out.items():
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
