"""Fixtures of the mock's tests: a raw pymavlink ground station."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.sitl_mock.mock_helpers import Client, RawClient

# The fleet fixtures (mock_fleet, fast_fleet) come from the sitl_mock pytest plugin.
__all__ = ["raw_client"]


@pytest.fixture
def raw_client() -> Iterator[Client]:
    """A factory: ``c = raw_client(port)`` binds a :class:`RawClient` ground station to the
    port a vehicle sends to; closed at teardown."""
    clients: list[RawClient] = []

    def make(port: int) -> RawClient:
        c = RawClient(port)
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.close()
