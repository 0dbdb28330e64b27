"""Structured logs: one JSON object per line, with the id of the request being served.

``REQUEST_ID`` holds the id for the duration of a request (tasks started while serving it copy
it), so every line logged on its behalf carries it. ``logging_config`` is the ``dictConfig`` of
the service's loggers and uvicorn's; uvicorn's own access log is off: ``gyrodrift.access``
writes one richer line per request instead.
"""

from __future__ import annotations

import logging
import logging.config
from contextvars import ContextVar
from datetime import UTC, datetime
from typing import Any

import orjson

from app.settings import Settings

__all__ = ["REQUEST_ID", "JsonFormatter", "logging_config", "configure_logging"]

REQUEST_ID: ContextVar[str | None] = ContextVar("gyrodrift_request_id", default=None)

_LEVELS = {"trace": "DEBUG"}


class JsonFormatter(logging.Formatter):
    """``time``, ``level``, ``logger``, ``message``, ``request_id`` (while serving one), the
    record's ``fields`` (``extra={"fields": {...}}``), and ``exception`` when there is one."""

    def format(self, record: logging.LogRecord) -> str:
        document: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
        }
        request_id = getattr(record, "request_id", None) or REQUEST_ID.get()
        if request_id is not None:
            document["request_id"] = request_id
        fields = getattr(record, "fields", None)
        if isinstance(fields, dict):
            document.update(fields)
        if record.exc_info:
            document["exception"] = self.formatException(record.exc_info)
        return orjson.dumps(document, default=str).decode()


class TextFormatter(logging.Formatter):
    """A plain line for a terminal, with the request id and fields appended."""

    def format(self, record: logging.LogRecord) -> str:
        line = super().format(record)
        request_id = getattr(record, "request_id", None) or REQUEST_ID.get()
        fields = getattr(record, "fields", None)
        extras = ([f"request_id={request_id}"] if request_id else []) + (
            [f"{k}={v}" for k, v in fields.items()] if isinstance(fields, dict) else []
        )
        return f"{line} {' '.join(extras)}" if extras else line


def logging_config(settings: Settings) -> dict[str, Any]:
    level = _LEVELS.get(settings.log_level, settings.log_level.upper())
    formatter = (
        {"()": JsonFormatter}
        if settings.log_format == "json"
        else {"()": TextFormatter, "fmt": "%(asctime)s %(levelname)s %(name)s %(message)s"}
    )
    handler = {
        "class": "logging.StreamHandler",
        "formatter": "default",
        "stream": "ext://sys.stderr",
    }
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"default": formatter},
        "handlers": {"default": handler},
        "loggers": {
            "gyrodrift": {"handlers": ["default"], "level": level, "propagate": False},
            "uvicorn": {"handlers": ["default"], "level": level, "propagate": False},
            "uvicorn.error": {"level": level, "propagate": True},
            "uvicorn.access": {"handlers": [], "level": "WARNING", "propagate": False},
        },
    }


def configure_logging(settings: Settings) -> None:
    logging.config.dictConfig(logging_config(settings))
