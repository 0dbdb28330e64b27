"""Whether the suite runs in CI, where a missing server, tool or file is a failure, not a skip.

``.ci/run`` sets ``CI=true`` itself, so this holds whatever the CI runner exports. Outside CI a
test that needs something absent (redis-server, nginx, Chromium, Java, npm) skips with the reason.
"""

from __future__ import annotations

import os
from typing import NoReturn

import pytest

IN_CI = os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def missing(reason: str) -> NoReturn:
    """Stop a test that needs something absent: a failure in CI, a skip elsewhere."""
    if IN_CI:
        pytest.fail(f"{reason} (required in CI)", pytrace=False)
    pytest.skip(reason, allow_module_level=True)
