"""A canceled or timed-out job stops its native bake: run_job returns with no bake thread left
behind (before, the runner gave up on the job and the bake ran on, holding the worker)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from microbake import images
from microbake.api.models import normalise_params
from microbake.service.config import Settings
from microbake.service.db import Asset, Database, Job
from microbake.service.store import make_store
from microbake.worker.runner import run_job

from ..service.conftest import wait_until


def _service(tmp_path: Path, **env: Any):  # type: ignore[no-untyped-def]
    settings = Settings(data_dir=tmp_path / "data", heartbeat_seconds=0.2, **env)
    db = Database(settings.database_url)
    db.migrate()
    return settings, db, make_store(settings)


def _slow_omm_job(tmp_path: Path, db: Database, store) -> str:  # type: ignore[no-untyped-def]
    """An OBJ quad over a 2048^2 noise texture at level 12: a bake of many seconds."""
    obj = tmp_path / "quad.obj"
    obj.write_text("vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nv 0 0 0\nf 1/1 1/2 1/3\nf 1/1 1/3 1/4\n")
    png = tmp_path / "noise.png"
    a = (np.random.default_rng(5).random((2048, 2048)) * 255).astype(np.uint8)
    images.save_png(png, np.dstack([np.zeros((2048, 2048, 3), np.uint8), a]))
    shas = {}
    with db.session() as s:
        for p in (obj, png):
            sha = store.put_bytes(p.read_bytes())
            shas[p.name] = sha
            s.add(Asset(sha256=sha, size=p.stat().st_size, media_type="application/octet-stream", filename=p.name))
        params = normalise_params("omm", {"level": 12})
        s.add(
            Job(
                id="slow",
                kind="omm",
                status="queued",
                inputs={"mesh": shas["quad.obj"], "texture": shas["noise.png"]},
                params=params,
                cache_key="k",
            )
        )
    return "slow"


def _run_and_cancel(settings, db, store, job_id: str, cancel: bool) -> str:  # type: ignore[no-untyped-def]
    box: dict[str, str] = {}
    t = threading.Thread(target=lambda: box.update(result=run_job(job_id, settings, db, store)))
    t.start()

    def baking() -> bool:
        with db.session() as s:
            j = s.get(Job, job_id)
            return j.status == "running" and j.stage.startswith("baking")

    wait_until(baking, timeout=120, what="the bake to start")
    if cancel:
        with db.session() as s:
            s.get(Job, job_id).status = "canceled"
    t.join(timeout=120)
    assert not t.is_alive(), "run_job did not return"
    return box["result"]


def test_cancel_stops_the_native_bake(tmp_path: Path) -> None:
    settings, db, store = _service(tmp_path)
    job = _slow_omm_job(tmp_path, db, store)
    assert _run_and_cancel(settings, db, store, job, cancel=True) == "canceled"
    assert not [t for t in threading.enumerate() if t.name == "omm-bake"]  # the bake thread is gone
    with db.session() as s:
        assert s.get(Job, job).status == "canceled"


def test_the_soft_time_limit_stops_the_native_bake(tmp_path: Path) -> None:
    settings, db, store = _service(tmp_path, job_time_limit=60, job_soft_time_limit=1)
    job = _slow_omm_job(tmp_path, db, store)
    assert _run_and_cancel(settings, db, store, job, cancel=False) == "timed out"
    assert not [t for t in threading.enumerate() if t.name == "omm-bake"]
    with db.session() as s:
        j = s.get(Job, job)
        assert j.status == "failed" and j.error["status"] == 504 and "time limit of 1 s" in j.error["detail"]


def test_a_canceled_token_stops_a_dmm_compress_in_the_pipeline(tmp_path: Path) -> None:
    from microbake.cancel import CancelToken
    from microbake.errors import Canceled
    from microbake.worker.pipeline import run_pipeline

    from ..dmm_fixtures import displacement_bary

    data, _ = displacement_bary(w=6, h=6, level=5, kind="noise")
    (tmp_path / "in.bary").write_bytes(data)
    token = CancelToken()
    token.cancel()
    params = normalise_params("dmm-compress", {})
    with pytest.raises(Canceled):
        run_pipeline(
            "dmm-compress",
            {"bary": tmp_path / "in.bary"},
            {"bary": "in.bary"},
            params,
            tmp_path,
            lambda p, s: None,
            cancel=token,
        )


def test_an_internal_error_names_no_server_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from microbake.worker import runner

    settings, db, store = _service(tmp_path)
    job = _slow_omm_job(tmp_path, db, store)
    secret = str(settings.data_dir / "work" / "secret.bin")

    def broken(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise RuntimeError(f"cannot read {secret}")  # a bug whose message holds a server path

    monkeypatch.setattr(runner, "run_pipeline", broken)
    assert run_job(job, settings, db, store) == "failed (internal)"
    with db.session() as s:
        err = s.get(Job, job).error
    assert err["status"] == 500 and "RuntimeError" in err["detail"]
    assert str(settings.data_dir) not in err["detail"] and str(tmp_path) not in err["detail"]
