"""Shared fixtures: an isolated cache folder and small synthetic demonstrations."""

from __future__ import annotations

import os

import pytest

from bidexhd.assets.registry import AssetRegistry
from bidexhd.demonstrations.format import Demonstration
from factories import make_demo


@pytest.fixture(scope="session", autouse=True)
def isolated_cache(tmp_path_factory):
    """Every test run starts from an empty cache, so cold paths are exercised too."""
    previous = os.environ.get("BIDEXHD_CACHE")
    os.environ["BIDEXHD_CACHE"] = str(tmp_path_factory.mktemp("bidexhd-cache"))
    yield
    if previous is None:
        os.environ.pop("BIDEXHD_CACHE", None)
    else:
        os.environ["BIDEXHD_CACHE"] = previous


@pytest.fixture(scope="session")
def registry() -> AssetRegistry:
    return AssetRegistry()


@pytest.fixture
def demo() -> Demonstration:
    return make_demo()
