"""/metrics: Prometheus collectors over the jobs table, and the API process's own counters.

Job totals come from one aggregate query per scrape. Garbage collection deletes old jobs,
so before it does it adds what they contributed to ``retired_counters`` (:func:`retire`):
a counter is the live sum plus the retired part, and never goes down.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

from prometheus_client import CollectorRegistry, Counter
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily, Metric
from prometheus_client.registry import Collector
from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from microbake.service.db import Database, Job, RetiredCounter

__all__ = ["BUCKETS", "ServiceMetrics", "job_totals", "retire"]

BUCKETS = (0.1, 0.5, 1, 2, 5, 10, 30, 60, 300, 1800)  # seconds, job durations
STATES = ("queued", "running", "succeeded", "failed", "canceled")


def job_totals(s: Session, *where: Any) -> dict[str, float]:
    """What the succeeded jobs matching ``where`` add to each counter (name -> value)."""
    done = Job.status == "succeeded"
    out: dict[str, float] = {}
    for kind, bake_s, mt in s.execute(
        select(Job.kind, func.sum(Job.bake_seconds), func.sum(Job.micro_triangles))
        .where(done, *where)
        .group_by(Job.kind)
    ).all():
        out[f"bake_seconds|{kind}"] = float(bake_s or 0.0)
        out[f"micro_triangles|{kind}"] = float(mt or 0)
    # one aggregate row, whatever the number of jobs: count, sum, then a count per bucket
    count, total, *in_bucket = s.execute(
        select(
            func.count(),
            func.coalesce(func.sum(Job.duration_seconds), 0.0),
            *(func.coalesce(func.sum(case((Job.duration_seconds <= b, 1), else_=0)), 0) for b in BUCKETS),
        ).where(done, Job.duration_seconds.is_not(None), *where)
    ).one()
    out["job_duration_seconds_count"] = float(count)
    out["job_duration_seconds_sum"] = float(total)
    for b, n in zip(BUCKETS, in_bucket, strict=True):
        out[f"job_duration_seconds_bucket|{b}"] = float(n)
    return out


def retire(s: Session, job_ids: Iterable[str]) -> None:
    """Adds what these jobs contribute to the counters to ``retired_counters``; call it in
    the transaction that deletes them."""
    ids = list(job_ids)
    if not ids:
        return
    for name, value in job_totals(s, Job.id.in_(ids)).items():
        if not value:
            continue
        row = s.get(RetiredCounter, name)
        if row is None:
            s.add(RetiredCounter(name=name, value=value))
        else:
            row.value += value


class _JobCollector(Collector):
    def __init__(self, db: Database) -> None:
        self.db = db

    def collect(self) -> Iterator[Metric]:
        with self.db.session() as s:
            by_state = dict(s.execute(select(Job.status, func.count()).group_by(Job.status)).all())
            live = job_totals(s)
            retired = {r.name: r.value for r in s.scalars(select(RetiredCounter)).all()}

        def total(name: str) -> float:
            return live.get(name, 0.0) + retired.get(name, 0.0)

        jobs = GaugeMetricFamily("microbake_jobs", "Jobs by state.", labels=["state"])
        for st in STATES:
            jobs.add_metric([st], by_state.get(st, 0))
        yield jobs
        yield GaugeMetricFamily("microbake_queue_depth", "Jobs waiting for a worker.", value=by_state.get("queued", 0))
        buckets = [(str(float(b)), total(f"job_duration_seconds_bucket|{b}")) for b in BUCKETS]
        yield HistogramMetricFamily(
            "microbake_job_duration_seconds",
            "Wall time of succeeded jobs, start to finish.",
            buckets=[*buckets, ("+Inf", total("job_duration_seconds_count"))],
            sum_value=total("job_duration_seconds_sum"),
        )
        kinds = sorted({k.split("|", 1)[1] for k in (*live, *retired) if k.startswith("bake_seconds|")})
        bake = CounterMetricFamily(
            "microbake_bake_seconds", "Seconds spent in the bakers, by job kind.", labels=["kind"]
        )
        tris = CounterMetricFamily("microbake_micro_triangles", "Micro-triangles baked, by job kind.", labels=["kind"])
        for kind in kinds:
            bake.add_metric([kind], total(f"bake_seconds|{kind}"))
            tris.add_metric([kind], total(f"micro_triangles|{kind}"))
        yield bake
        yield tris


class ServiceMetrics:
    """One registry per app: the job collector and the API process's failure counters."""

    def __init__(self, db: Database) -> None:
        self.registry = CollectorRegistry()
        self.registry.register(_JobCollector(db))
        self.reaper_failures = Counter(
            "microbake_reaper_failures", "Reaper passes that failed (see the API log).", registry=self.registry
        )
        self.gc_failures = Counter(
            "microbake_gc_failures", "Garbage collections that failed (see the API log).", registry=self.registry
        )
        self.enqueue_failures = Counter(
            "microbake_enqueue_failures",
            "Jobs the API could not send to the broker (answered 503).",
            registry=self.registry,
        )
