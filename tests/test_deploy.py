"""The lab deployment files: compose.yaml's structure, nginx.conf agreeing with the settings.

There is no container engine here, so compose.yaml is checked as data; nginx.conf is also
checked by ``nginx -t`` (with the replicas' names pointed at loopback). Without nginx that test
skips, except in CI (``CI`` set), where it fails: ``scripts/ensure-nginx.sh`` installs nginx.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from app.settings import MiB, Settings
from tests import ci

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "compose.yaml"
NGINX_CONF = ROOT / "deploy" / "nginx.conf"
REPLICAS = ("replica-a", "replica-b")


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    document: dict[str, Any] = yaml.safe_load(COMPOSE.read_text())
    return document


def _nginx_directives(name: str) -> list[str]:
    pattern = rf"^[ \t]*{name}[ \t]+([^;{{\n]+);"
    return re.findall(pattern, NGINX_CONF.read_text(), flags=re.MULTILINE)


def test_services_and_their_wiring(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert set(services) == {"redis", "proxy", "worker", *REPLICAS}
    for name in REPLICAS:
        replica = services[name]
        assert replica["build"] == "."
        env = replica["environment"]
        assert env["GYRODRIFT_REDIS_URL"] == "redis://redis:6379/0"
        Settings.model_validate({k.removeprefix("GYRODRIFT_").lower(): v for k, v in env.items()})
        assert replica["depends_on"]["redis"]["condition"] == "service_healthy"
        assert "/readyz" in " ".join(replica["healthcheck"]["test"])
        assert "ports" not in replica  # reached through the proxy only
        grace = replica["stop_grace_period"]
        assert float(grace.removesuffix("s")) > Settings().graceful_shutdown_s
    proxy = services["proxy"]
    assert proxy["ports"] == ["8080:8080"]
    assert "./deploy/nginx.conf:/etc/nginx/nginx.conf:ro" in proxy["volumes"]
    assert {n: d["condition"] for n, d in proxy["depends_on"].items()} == dict.fromkeys(
        REPLICAS, "service_healthy"
    )
    for service in services.values():
        assert service["healthcheck"]["test"][0] == "CMD"


def test_redis_is_bounded_and_not_persisted(compose: dict[str, Any]) -> None:
    command = compose["services"]["redis"]["command"]
    options = dict(zip(command[1::2], command[2::2], strict=True))
    assert options["--maxmemory-policy"] == "allkeys-lru"
    assert re.fullmatch(r"\d+[mg]b", options["--maxmemory"])
    assert options["--save"] == "" and options["--appendonly"] == "no"
    assert "ports" not in compose["services"]["redis"]


def test_nginx_agrees_with_the_settings(compose: dict[str, Any]) -> None:
    env = compose["services"]["replica-a"]["environment"]
    body_limit = int(env["GYRODRIFT_MAX_BODY_BYTES"])
    assert body_limit == Settings().max_body_bytes
    (size,) = _nginx_directives("client_max_body_size")
    assert size.endswith("m") and int(size[:-1]) * MiB == body_limit
    (read_timeout,) = _nginx_directives("proxy_read_timeout")
    assert float(read_timeout.removesuffix("s")) > float(env["GYRODRIFT_COMPUTE_TIMEOUT_S"])
    servers = _nginx_directives("server")
    assert [s.split()[0] for s in servers] == [f"{r}:8000" for r in REPLICAS]
    (listen,) = _nginx_directives("listen")
    assert listen == "8080"


def test_nginx_accepts_the_config(tmp_path: Path) -> None:
    if shutil.which("nginx") is None:
        ci.missing("nginx is not installed (scripts/ensure-nginx.sh installs it)")
    text = NGINX_CONF.read_text()
    for name in REPLICAS:
        text = text.replace(f"{name}:8000", "127.0.0.1:8000")
    text = text.replace("pid /tmp/nginx.pid;", f"pid {tmp_path / 'nginx.pid'};")
    conf = tmp_path / "nginx.conf"
    conf.write_text(text)
    done = subprocess.run(
        ["nginx", "-t", "-q", "-p", str(tmp_path), "-e", "stderr", "-c", str(conf)],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert done.returncode == 0, done.stderr
