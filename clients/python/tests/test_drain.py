"""Draining: what a client sees when the server gets SIGTERM.

How the server behaves (observed, and what these tests pin down): on SIGTERM it
marks itself draining and closes its listener at once, so new connections are
refused; requests on connections that are already open and still busy keep being
served for up to ``server.shutdown_grace_s``. A frame already handed to its actor is
answered normally; a frame admitted before the drain (``100 Continue`` sent) whose body
arrives after it has not started and is refused, and requests that reach a handler
after the drain began get 503 ``draining`` (gRPC
``UNAVAILABLE`` with ``sgnav-problem-type``), which the client raises as
``DrainingError``; once the busy connections are done, only connection errors are
left (``SgnavConnectionError``). Over HTTP/1 a request whose headers arrived before
the drain reaches its handler after it, deterministically; over HTTP/2 the server's
GOAWAY races new calls (see ``test_grpc_drain``).

Ordering uses explicit signals: the server's ``100 Continue`` (a request's handler
is reading its body; a frame has been admitted), the decode-stage count in
``/metrics`` (a frame reached its actor) and new connections being refused (the drain
has begun).
"""

from __future__ import annotations

import json
import signal
import threading
from typing import Any
from urllib.parse import urlsplit

import pytest
import requests
import requests.adapters
from requests.structures import CaseInsensitiveDict

from _support import CAMERA, LOOK_X, STALL_LABEL, HeldRequest, Server, flat_depth, hold_frame
from sgnav_client import Client, DrainingError, RetryPolicy, SgnavConnectionError
from test_retries import Background

FAST = RetryPolicy(max_attempts=2, backoff_initial_s=0.01)


class HeldBodyAdapter(requests.adapters.BaseAdapter):
    """A ``requests`` adapter that sends each request as a :class:`HeldRequest`:
    :attr:`in_handler` is set once the server's handler is reading the body, which is
    held until :attr:`gate` is set. The answer comes back as a normal
    ``requests.Response``, so the client's own error mapping handles it."""

    def __init__(self) -> None:
        super().__init__()
        self.in_handler = threading.Event()
        self.gate = threading.Event()

    def send(self, request: requests.PreparedRequest, *args: Any, **kwargs: Any) -> requests.Response:
        url = urlsplit(request.url or "")
        body = request.body if isinstance(request.body, bytes) else b""
        held = HeldRequest(f"{url.scheme}://{url.netloc}", request.method or "GET", url.path, body, dict(request.headers))
        self.in_handler.set()
        assert self.gate.wait(30)
        status, reason, headers, content = held.release()
        resp = requests.Response()
        resp.status_code, resp.reason, resp._content = status, reason, content
        resp.headers = CaseInsensitiveDict(headers)
        resp.url, resp.request = request.url or "", request
        return resp

    def close(self) -> None:
        pass


@pytest.fixture
def draining_server(start_server: Any) -> Server:
    return start_server(SESSION__FAULT_INJECTION="true", SERVER__SHUTDOWN_GRACE_S="30")  # type: ignore[no-any-return]


def test_http_drain(draining_server: Server) -> None:
    srv = draining_server
    held = HeldBodyAdapter()
    late_http = requests.Session()
    late_http.mount("http://", held)
    with Client(srv.url, retry=FAST) as c, Client(srv.url, retry=FAST, http_session=late_http) as late:
        s = c.session("a bed", CAMERA)
        in_flight = Background(s, STALL_LABEL)  # handed to its actor before the drain
        srv.wait_decoded(1)
        admitted = hold_frame(srv.url, s.session_id, 2)  # admitted, body not yet sent
        opening: dict[str, BaseException] = {}

        def open_late() -> None:
            try:
                late.session("a chair", CAMERA)
            except BaseException as e:  # noqa: BLE001
                opening["error"] = e

        t = threading.Thread(target=open_late, daemon=True)
        t.start()
        assert held.in_handler.wait(10), "the create request reached its handler"
        assert srv.proc is not None
        srv.proc.send_signal(signal.SIGTERM)
        srv.wait_listener_closed()
        held.gate.set()
        t.join(10)
        error = opening.get("error")
        assert isinstance(error, DrainingError), repr(error)
        assert (error.status, error.type) == (503, "urn:sgnav:problem:draining")
        assert error.retry_after_s == 1.0
        status, _, _, body = admitted.release()
        assert status == 503 and json.loads(body)["type"] == "urn:sgnav:problem:draining", "admitted, not started"
        assert in_flight.join().seq == 1, "the frame in flight is answered"
        with pytest.raises(SgnavConnectionError):
            s.step(flat_depth(), LOOK_X)
    assert srv.proc.wait(timeout=30) == 0


def test_grpc_drain(draining_server: Server) -> None:
    """The frame in flight on the Navigate stream is answered during the drain.

    Calls started meanwhile on the same HTTP/2 connection are refused either as
    draining (the server handled them before its GOAWAY reached the client) or with a
    connection error (the client saw the GOAWAY first and found the listener closed):
    which one depends on the server's task scheduling, so both are accepted here; the
    gRPC mapping of the draining status itself is pinned in test_errors.py. Once the
    server has exited, every call is a connection error."""
    srv = draining_server
    with Client(srv.url, transport="grpc", retry=FAST) as g:
        s = g.session("a bed", CAMERA)
        in_flight = Background(s, STALL_LABEL)
        srv.wait_decoded(1)
        assert srv.proc is not None
        srv.proc.send_signal(signal.SIGTERM)
        srv.wait_listener_closed()
        with pytest.raises((DrainingError, SgnavConnectionError)) as info:
            g.session("a table", CAMERA)
        if isinstance(info.value, DrainingError):
            assert info.value.status == 503
        assert in_flight.join().seq == 1, "the frame in flight is answered"
        assert srv.proc.wait(timeout=30) == 0
        with pytest.raises(SgnavConnectionError):
            s.step(flat_depth(), LOOK_X)
