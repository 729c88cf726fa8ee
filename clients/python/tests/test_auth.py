"""API keys through the client: ``api_key=`` over HTTP and gRPC, 401 and 403 as typed
exceptions, and a robot key seeing only its own sessions."""

from __future__ import annotations

import hashlib
from typing import Any

import pytest

from _support import CAMERA, LOOK_X, Server, flat_depth
from sgnav_client import Client, ForbiddenError, QuotaExceededError, RetryPolicy, UnauthenticatedError

TRANSPORTS = ["http", "grpc"]
NO_RETRY = RetryPolicy(max_attempts=1)
KEYS = {"r1": ("robot", "sgk_python_r1"), "r2": ("robot", "sgk_python_r2"), "dash": ("viewer", "sgk_python_dash")}
# r2 may hold one live session at a time.
QUOTAS = {"r2": "{max_sessions = 1}"}


def _keys_setting() -> str:
    entries = []
    for name, (role, key) in KEYS.items():
        digest = hashlib.sha256(key.encode()).hexdigest()
        quota = f", quota={QUOTAS[name]}" if name in QUOTAS else ""
        entries.append(f'{{name="{name}", role="{role}", hash="sha256:{digest}"{quota}}}')
    return "[" + ", ".join(entries) + "]"


@pytest.fixture(scope="module")
def keyed(request: Any) -> Any:
    s = Server({"AUTH__KEYS": _keys_setting()}).start()
    request.addfinalizer(s.stop)
    return s


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_keys_roles_and_owners(keyed: Server, transport: str) -> None:
    with Client(keyed.url, transport=transport, retry=NO_RETRY) as anonymous:
        with pytest.raises(UnauthenticatedError) as info:
            anonymous.session("a bed", CAMERA)
        assert info.value.status == 401
    with Client(keyed.url, "sgk_not_configured", transport=transport, retry=NO_RETRY) as wrong:
        with pytest.raises(UnauthenticatedError):
            wrong.list_sessions()
    with (
        Client(keyed.url, KEYS["r1"][1], transport=transport) as r1,
        Client(keyed.url, KEYS["r2"][1], transport=transport) as r2,
        Client(keyed.url, KEYS["dash"][1], transport=transport, retry=NO_RETRY) as viewer,
    ):
        with r1.session("a bed", CAMERA) as mine, r2.session("a chair", CAMERA) as theirs:
            assert mine.step(flat_depth(), LOOK_X).seq == 1
            ids = {s.session_id for s in r1.list_sessions()}
            assert mine.session_id in ids and theirs.session_id not in ids
            seen = {s.session_id for s in viewer.list_sessions()}
            assert {mine.session_id, theirs.session_id} <= seen
            with pytest.raises(ForbiddenError) as denied:
                viewer.session("a sofa", CAMERA)
            assert denied.value.status == 403
            with pytest.raises(QuotaExceededError) as over:
                Client(keyed.url, KEYS["r2"][1], transport=transport, retry=NO_RETRY).session("a sofa", CAMERA)
            assert over.value.status == 429 and over.value.retry_after_s == 1.0
