"""The distributed tests build their own network namespaces (deploy/netns.py): root only, else skipped."""

from __future__ import annotations

import pytest

from deploy.netns import unavailable
from tests.distributed.site import NetnsSite


@pytest.fixture
def netns_site(tmp_path):
    """A started vehicle + link + edge site in fresh namespaces; everything removed afterwards."""
    why = unavailable()
    if why:
        pytest.skip(f"distributed tests need network namespaces: {why}")
    site = NetnsSite(tmp_path)
    try:
        site.start()
        yield site
    finally:
        site.close()
