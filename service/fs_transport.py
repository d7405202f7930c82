"""kombu's filesystem transport with atomic message files.

kombu writes a message straight to its final ``*.msg`` name, so a consumer polling the
folder can take a half-written file (seen here: the worker died on the truncated JSON and
the message was lost). Here the producer writes a temporary name and renames it into
place; a file that still cannot be decoded is set aside (``<queue folder>/../bad``)
instead of stopping the worker.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path
from queue import Empty
from time import monotonic
from typing import Any

from kombu.transport import TRANSPORT_ALIASES, filesystem
from kombu.utils import json as kjson

from microbake.files import atomic_write

__all__ = ["SCHEME", "Transport", "register"]

SCHEME = "microbake-fs"


class Channel(filesystem.Channel):
    def _put(self, queue: Any, message: Any, **kwargs: Any) -> None:  # type: ignore[override]
        name = f"{round(monotonic() * 1000)}_{uuid.uuid4()}.{queue}.msg"
        data = str(kjson.dumps(message))  # type: ignore[no-untyped-call]
        # atomic: a consumer sees the whole file or none (the temporary name starts with ".")
        atomic_write(Path(self.data_folder_out) / name, data.encode("utf-8"))

    def _get(self, queue: Any, timeout: Any = None) -> Any:
        find = f"{queue}.msg"
        for filename in sorted(os.listdir(self.data_folder_in)):
            if filename.startswith(".") or filename.partition(".")[2] != find:
                continue
            src = os.path.join(self.data_folder_in, filename)
            taken = os.path.join(self.processed_folder, f"{os.getpid()}-{filename}")
            try:
                os.replace(src, taken)  # the one consumer that renames it owns it
            except OSError:
                continue
            try:
                with open(taken, "rb") as f:
                    payload = f.read()
                message = kjson.loads(payload.decode("utf-8"))  # type: ignore[no-untyped-call]
            except (OSError, ValueError):
                bad = Path(self.data_folder_in).parent / "bad"
                bad.mkdir(exist_ok=True)
                os.replace(taken, bad / filename)
                continue
            os.remove(taken)
            return message
        raise Empty()


class Transport(filesystem.Transport):
    Channel = Channel


def register() -> None:
    TRANSPORT_ALIASES[SCHEME] = "microbake.service.fs_transport:Transport"
