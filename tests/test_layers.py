"""The layers go one way (docs/architecture.md, "Layers and seams").

- ``microbake.service`` never imports ``microbake.worker``: the API enqueues the task by its
  name (``microbake.api.contract.TASK_NAME``) through Celery, and learns what a worker did
  from the jobs table.
- ``microbake.worker`` imports of the service only its persistence layer: ``config``,
  ``db``, ``store`` and ``queue`` (the broker configuration both sides share).
- The API process never loads the native extension (nor any baker).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORKER_MAY_USE = {
    "microbake.service.config",
    "microbake.service.db",
    "microbake.service.store",
    "microbake.service.queue",
}


def _imports(folder: Path, package: str) -> dict[str, set[str]]:
    """file -> every module (or module.attribute) it imports, function-level imports included."""
    out: dict[str, set[str]] = {}
    for path in sorted(folder.rglob("*.py")):
        names: set[str] = set()
        here = [*package.split("."), *path.relative_to(folder).parts[:-1]]  # the package the file is in
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the file's package upwards
                    base = ".".join([*here[: len(here) - node.level + 1], *([base] if base else [])])
                names.add(base)
                names.update(f"{base}.{a.name}" for a in node.names)
        out[path.relative_to(folder).as_posix()] = names
    return out


def _worker_violations(imports: dict[str, set[str]]) -> dict[str, list[str]]:
    found = {}
    for f, names in imports.items():
        bad = sorted(
            n
            for n in names
            if n.startswith("microbake.service")
            and n != "microbake.service"
            and n not in WORKER_MAY_USE
            and n.rsplit(".", 1)[0] not in WORKER_MAY_USE  # `from ...db import Job`: an attribute
        )
        if bad:
            found[f] = bad
    return found


def _service_violations(imports: dict[str, set[str]]) -> dict[str, list[str]]:
    found = {f: sorted(n for n in names if n.startswith("microbake.worker")) for f, names in imports.items()}
    return {f: n for f, n in found.items() if n}


def test_the_service_never_imports_the_worker() -> None:
    assert _service_violations(_imports(ROOT / "service", "microbake.service")) == {}


def test_the_worker_uses_only_the_service_persistence_layer() -> None:
    imports = _imports(ROOT / "worker", "microbake.worker")
    assert any("microbake.service.db" in names for names in imports.values())  # the seam is in use
    assert _worker_violations(imports) == {}


def test_the_import_checks_see_a_violation(tmp_path: Path) -> None:
    """The checks above can fail: function-level and relative imports are seen too."""
    (tmp_path / "service" / "routes").mkdir(parents=True)
    (tmp_path / "service" / "routes" / "x.py").write_text("def f():\n    from microbake.worker.pipeline import run\n")
    assert _service_violations(_imports(tmp_path / "service", "microbake.service")) == {
        "routes/x.py": ["microbake.worker.pipeline", "microbake.worker.pipeline.run"]
    }
    (tmp_path / "worker").mkdir()
    (tmp_path / "worker" / "y.py").write_text("from ..service.db import Job\nfrom ..service.routes import jobs\n")
    assert _worker_violations(_imports(tmp_path / "worker", "microbake.worker")) == {
        "y.py": ["microbake.service.routes", "microbake.service.routes.jobs"]
    }


_API_PROCESS = r"""
import json, sys
from fastapi.testclient import TestClient
from microbake.service.app import create_app
from microbake.service.config import load_settings

app = create_app(load_settings(), open_access=True, run_reaper=False)
with TestClient(app) as c:
    assert c.get("/openapi.json").status_code == 200
    assert c.get("/readyz").status_code in (200, 503)
    up = c.post("/v1/assets", params={"filename": "quad.obj"}, content=b"vt 0 0\nf 1/1 1/1 1/1\n")
    assert up.status_code == 201, up.text
    job = c.post("/v1/jobs", json={"kind": "validate", "inputs": {"bary": up.json()["sha256"]}})
    assert job.status_code == 202, job.text
print(json.dumps(sorted(m for m in sys.modules if m.startswith("microbake"))))
"""


def test_the_api_process_loads_no_native_code_and_no_worker(tmp_path: Path) -> None:
    """Started, served an upload and a job: still no microbake._native, no worker module."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MICROBAKE_")}
    env["MICROBAKE_DATA_DIR"] = str(tmp_path / "data")
    run = subprocess.run(
        [sys.executable, "-c", _API_PROCESS], env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert run.returncode == 0, run.stderr
    modules = json.loads(run.stdout.strip().splitlines()[-1])
    assert "microbake.service.app" in modules and "microbake.api.contract" in modules  # it did run
    assert [m for m in modules if m == "microbake._native" or m.startswith("microbake.worker")] == []
    for baker in ("microbake.omm", "microbake.omm_assets", "microbake.dispc1", "microbake.dmm", "microbake.bary"):
        assert baker not in modules
