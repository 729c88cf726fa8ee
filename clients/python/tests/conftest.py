"""Fixtures: servers (see ``_support.Server``) and cuttable proxies."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from _support import Server, TcpProxy


@pytest.fixture(scope="session")
def server() -> Iterator[Server]:
    """The shared server; fault injection is on so tests can stall or crash actors."""
    s = Server({"SESSION__FAULT_INJECTION": "true"}).start()
    yield s
    s.stop()


@pytest.fixture
def start_server() -> Iterator[Callable[..., Server]]:
    """Starts extra servers with ``SECTION__KEY=value`` settings; all stop at the end."""
    started: list[Server] = []

    def start(**config: str) -> Server:
        s = Server(dict(config)).start()
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


@pytest.fixture
def proxy() -> Iterator[Callable[[Server], TcpProxy]]:
    made: list[TcpProxy] = []

    def make(target: Server) -> TcpProxy:
        p = TcpProxy(target.port)
        made.append(p)
        return p

    yield make
    for p in made:
        p.close()
