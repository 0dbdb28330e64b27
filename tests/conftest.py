"""Suite-wide options: tests marked ``slow`` run only when asked for with ``-m``.

``make test`` (plain ``pytest``) skips them; ``make test-all`` (``-m "slow or not slow"``) or
``pytest -m slow`` runs them.
"""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("-m"):
        return
    skip_slow = pytest.mark.skip(reason="slow: run with -m slow (or make test-all)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)
