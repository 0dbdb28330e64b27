"""``python -m app``: serve ``app.main:app`` with host, port, workers, log level from settings,
and the connection bounds (head and keep-alive timeouts, head size, connection cap) through
``app.http.protocol.GuardedHttpToolsProtocol``. Plain ``uvicorn app.main:app`` lacks those bounds
(the body deadline and the 501 are the app's own, so they hold either way).

With several workers, Prometheus metrics need a directory shared by them
(``PROMETHEUS_MULTIPROC_DIR``); if none is given, a fresh one is made for this run and removed
at exit.
"""

from __future__ import annotations

import functools
import os
import shutil
import signal
import sys
import tempfile
from types import FrameType

import uvicorn

from app.http.protocol import ConnectionLimits, GuardedHttpToolsProtocol
from app.logs import logging_config
from app.settings import MULTIPROC_ENV, Settings

# MULTIPROC_ENV is read by prometheus_client when it is first imported, in each worker: so it is
# set before they start (and this process imports nothing that imports it).


def _stopped(signum: int, frame: FrameType | None) -> None:
    sys.exit(0)


def main() -> None:
    settings = Settings()
    # uvicorn shuts down gracefully on SIGTERM, then raises the signal again to the handler that
    # was there before it: this one makes that a clean exit (status 0) rather than death by it.
    signal.signal(signal.SIGTERM, _stopped)
    made_dir: str | None = None
    if settings.workers > 1 and not os.environ.get(MULTIPROC_ENV):
        made_dir = tempfile.mkdtemp(prefix="gyrodrift-metrics-")
        os.environ[MULTIPROC_ENV] = made_dir
    try:
        uvicorn.run(
            "app.main:app",
            host=settings.host,
            port=settings.port,
            workers=settings.workers,
            log_level=settings.log_level,
            log_config=logging_config(settings),
            access_log=False,
            timeout_graceful_shutdown=int(settings.graceful_shutdown_s + 0.999),
            http=functools.partial(  # type: ignore[arg-type]
                GuardedHttpToolsProtocol,
                limits=ConnectionLimits(
                    header_timeout_s=settings.header_timeout_s,
                    max_header_bytes=settings.max_header_bytes,
                    max_connections=settings.max_connections,
                ),
            ),
            timeout_keep_alive=settings.keepalive_timeout_s,  # type: ignore[arg-type]
            h11_max_incomplete_event_size=settings.max_header_bytes,  # if h11 is chosen instead
        )
    finally:
        if made_dir is not None:
            shutil.rmtree(made_dir, ignore_errors=True)


if __name__ == "__main__":
    main()
