"""Clients generated from the live OpenAPI document, untouched, work against the live server."""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import pytest

from api_schemas import SEED_SCENARIO_REQUEST
from tests import ci
from tests.e2e.conftest import Server

BIN = Path(sys.executable).parent


def _run(command: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = os.environ | {"PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=240, check=False
    )
    assert done.returncode == 0, f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


def test_openapi_python_client_calls_both_operations(server: Server, tmp_path: Path) -> None:
    package = "gyrodrift_generated_client"
    generated = _run(
        [
            str(BIN / "openapi-python-client"),
            "generate",
            "--url",
            f"{server.base_url}/openapi.json",
            "--meta",
            "none",
            "--output-path",
            str(tmp_path / package),
        ],
        cwd=tmp_path,
    )
    # openapi-python-client types no image responses: the plot operations are generated without
    # a parsed body, and say so. Any other warning is a defect of the document.
    warnings = [
        line for line in generated.stdout.splitlines() if line.startswith("WARNING parsing")
    ]
    assert all("/plot." in line for line in warnings), generated.stdout[-3000:]
    sys.path.insert(0, str(tmp_path))
    try:
        client_mod: Any = importlib.import_module(package)
        predict: Any = importlib.import_module(f"{package}.api.predictions.predict_drift")
        get: Any = importlib.import_module(f"{package}.api.predictions.get_prediction")
        models: Any = importlib.import_module(f"{package}.models")

        with client_mod.Client(base_url=server.base_url, timeout=httpx.Timeout(60.0)) as client:
            body = models.PredictionRequest.from_dict(SEED_SCENARIO_REQUEST)
            response = predict.sync_detailed(client=client, body=body)
            assert response.status_code == 200, response.content[:500]
            prediction = response.parsed
            assert isinstance(prediction, models.Prediction)
            assert len(prediction.t_s) == 101 and len(prediction.omega_platform_rad_s.x) == 101
            assert prediction.intervals and prediction.intervals[0].t_start_s == 0.0
            assert response.headers["etag"] == f'"{prediction.id}"'

            # The attitude is one of two forms: a quaternion alone is sent as written, with no
            # default angles beside it.
            quaternion_body = models.PredictionRequest.from_dict(
                SEED_SCENARIO_REQUEST | {"attitude": {"quaternion": [1.0, 0.0, 0.0, 0.0]}}
            )
            assert "yaw_deg" not in quaternion_body.to_dict()["attitude"]
            by_quaternion = predict.sync_detailed(client=client, body=quaternion_body)
            assert by_quaternion.status_code == 200, by_quaternion.content[:500]

            fetched = get.sync_detailed(id=prediction.id, client=client)
            assert fetched.status_code == 200
            assert fetched.parsed.nu_rad_s == prediction.nu_rad_s

            missing = get.sync_detailed(id="0" * 64, client=client)
            assert missing.status_code == 404
            assert isinstance(missing.parsed, models.Problem) and missing.parsed.status == 404

            bad = models.PredictionRequest.from_dict(
                SEED_SCENARIO_REQUEST | {"site": {"latitude_deg": 91.0}}
            )
            rejected = predict.sync_detailed(client=client, body=bad)
            assert rejected.status_code == 422
            assert rejected.parsed.errors[0].loc == ["body", "site", "latitude_deg"]
    finally:
        sys.path.remove(str(tmp_path))
        for name in [m for m in sys.modules if m.startswith(package)]:
            del sys.modules[name]


@pytest.mark.java
@pytest.mark.skipif(shutil.which("java") is None and not ci.IN_CI, reason="Java is not installed")
def test_openapi_generator_validates_and_generates_typescript_and_java(
    server: Server, tmp_path: Path
) -> None:
    spec = tmp_path / "openapi.json"
    spec.write_bytes(httpx.get(f"{server.base_url}/openapi.json", timeout=10).content)
    cli = str(BIN / "openapi-generator-cli")
    validated = _run([cli, "validate", "-i", str(spec)], cwd=tmp_path)
    assert "No validation issues detected" in validated.stdout
    for generator, probe in (
        ("typescript-fetch", "apis/PredictionsApi.ts"),
        ("java", "src/main/java/org/openapitools/client/api/PredictionsApi.java"),
    ):
        out = tmp_path / generator
        done = _run(
            [cli, "generate", "-g", generator, "-i", str(spec), "-o", str(out)], cwd=tmp_path
        )
        assert "ERROR" not in done.stdout + done.stderr
        source = (out / probe).read_text()
        assert "predictDrift" in source and "getPrediction" in source
        models = out / (
            "models"
            if generator == "typescript-fetch"
            else "src/main/java/org/openapitools/client/model"
        )
        names = {p.stem for p in models.iterdir()}
        assert {"PredictionRequest", "Prediction", "Problem"} <= names
        assert not any(n.startswith("Body") or n.endswith(("Input", "Output")) for n in names), (
            names
        )


USAGE_TS = """\
import { Configuration, PredictionsApi } from "./index";
import type { PredictionRequest } from "./models";

// Keys off: a plain configuration, no credentials. The attitude is one of two forms.
const api = new PredictionsApi(new Configuration({ basePath: "http://127.0.0.1:8000" }));
const byQuaternion: PredictionRequest = {
  site: { latitudeDeg: 47.23 },
  attitude: { quaternion: [1, 0, 0, 0] },
  drift: { terms: [{ powers: [0, 0, 0], coefficients: [1e-6, 0, 0] }] },
  output: { tEndS: 10, stepS: 1 },
};
export const call = () => api.predictDrift({ predictionRequest: byQuaternion });
"""


@pytest.mark.java
@pytest.mark.skipif(shutil.which("java") is None and not ci.IN_CI, reason="Java is not installed")
@pytest.mark.skipif(shutil.which("npm") is None and not ci.IN_CI, reason="npm is not installed")
def test_typescript_client_compiles_with_tsc(server: Server, tmp_path: Path) -> None:
    """The typescript-fetch client and a call with a quaternion attitude, no key, type-check
    under tsc --strict (TypeScript from the npm registry)."""
    spec = tmp_path / "openapi.json"
    spec.write_bytes(httpx.get(f"{server.base_url}/openapi.json", timeout=10).content)
    out = tmp_path / "ts"
    cli = str(BIN / "openapi-generator-cli")
    _run([cli, "generate", "-g", "typescript-fetch", "-i", str(spec), "-o", str(out)], tmp_path)
    (out / "usage.ts").write_text(USAGE_TS)
    _run(["npm", "install", "--silent", "--no-save", "--no-audit", "typescript@5"], out)
    _run(
        [
            str(out / "node_modules" / ".bin" / "tsc"),
            "--noEmit",
            "--strict",
            "--target",
            "es2020",
            "--lib",
            "es2020,dom",
            "--moduleResolution",
            "node",
            "usage.ts",
        ],
        out,
    )
