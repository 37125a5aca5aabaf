"""Fixtures for the experiment tests: the ``tiny`` suite and one 2-worker LocalCluster."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from srvo.data.suites import build_suite


@pytest.fixture(scope="session")
def tiny_suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``srvo suite tiny``: one 12-frame 176x132 room, recorded at 88x66 (paper, mild)."""
    out = tmp_path_factory.mktemp("suite") / "tiny"
    build_suite("tiny", out)
    return out


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    """A LocalCluster of 2 single-threaded worker processes (what ``srvo experiment`` starts)."""
    distributed = pytest.importorskip("distributed")
    import logging

    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.CRITICAL,
    )
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
