"""Every documented problem type reaches the caller as its exception class, over both
transports, from the real server (draining: test_drain.py; session-busy and
too-many-sessions with retries: test_retries.py)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import grpc
import numpy as np
import pytest

from _support import CAMERA, LOOK_X, PANIC_LABEL, Server, det, flat_depth
from sgnav_client import (
    Client,
    Decision,
    EncodedImage,
    InvalidDetectionError,
    InvalidInputError,
    MalformedRequestError,
    PayloadTooLargeError,
    Pose,
    Problem,
    ProblemError,
    RetryPolicy,
    RouteNotFoundError,
    SessionFailedError,
    SessionNotFoundError,
    SgnavError,
    StaleSequenceError,
    TooManySessionsError,
    UnsupportedOptionError,
    errors,
)
from sgnav_client._grpc import status_error
from sgnav_client.errors import SLUG_STATUS, problem_error

TRANSPORTS = ["http", "grpc"]
NO_RETRY = RetryPolicy(max_attempts=1)


def _client(server: Server, transport: str, **kw: Any) -> Client:
    return Client(server.url, transport=transport, **kw)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_malformed_request_for_a_corrupt_jpeg(server: Server, transport: str) -> None:
    with _client(server, transport) as c, c.session("a bed", CAMERA) as s:
        with pytest.raises(MalformedRequestError) as info:
            s.step(flat_depth(), LOOK_X, [det()], rgb=EncodedImage("jpeg", b"not a jpeg at all"))
    e = info.value
    assert (e.status, e.type) == (400, "urn:sgnav:problem:malformed-request")
    assert e.field == "rgb.data" and e.detail
    assert isinstance(e, ProblemError) and isinstance(e, SgnavError)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_session_not_found(server: Server, transport: str) -> None:
    with _client(server, transport) as c:
        with pytest.raises(SessionNotFoundError) as info:
            c.attach("no-such-session")
        assert (info.value.status, info.value.slug) == (404, "session-not-found")
        s = c.session("a bed", CAMERA)
        other = c.attach(s.session_id)
        other.close()  # closed elsewhere: this handle's next frame finds no session
        with pytest.raises(SessionNotFoundError):
            s.step(flat_depth(), LOOK_X)
        s.close()  # a session already gone counts as closed


def test_route_not_found_for_a_wrong_base_url(server: Server) -> None:
    with Client(server.url + "/api") as c, pytest.raises(RouteNotFoundError) as info:
        c.list_sessions()
    assert info.value.status == 404


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_stale_sequence(server: Server, transport: str) -> None:
    with _client(server, transport) as c, c.session("a bed", CAMERA) as s:
        s.step(flat_depth(), LOOK_X)
        s.step(flat_depth(), LOOK_X)
        behind = c.attach(s.session_id, next_seq=1)
        with pytest.raises(StaleSequenceError) as info:
            behind.step(flat_depth(), LOOK_X)
        assert info.value.status == 409


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_payload_too_large(start_server: Any, transport: str) -> None:
    small = start_server(SERVER__MAX_BODY_BYTES="20000")
    # 160 x 120 float32 metres: 76800 bytes, well above the limit.
    with _client(small, transport, depth_encoding="f32_m") as c, c.session("a bed", CAMERA) as s:
        with pytest.raises(PayloadTooLargeError) as info:
            s.step(flat_depth(), LOOK_X)
        assert info.value.status == 413
        # The stream (gRPC) or connection (HTTP) is usable again for a frame that fits.
        tiny = np.full((CAMERA["height"], CAMERA["width"]), 2.5, dtype=np.float32)
        d = s.step(EncodedImage("png16_mm", _png16(tiny)), LOOK_X)
        assert d.seq == 2


def _png16(depth: np.ndarray) -> bytes:
    from sgnav_client._encoding import encode_depth

    return encode_depth(depth, "png16_mm").data


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_invalid_input_for_a_non_unit_quaternion(server: Server, transport: str) -> None:
    with _client(server, transport) as c, c.session("a bed", CAMERA) as s:
        with pytest.raises(InvalidInputError) as info:
            s.step(flat_depth(), Pose(position=(0, 0, 0.88), orientation=(0, 0, 0, 2)))
        assert (info.value.status, info.value.field) == (422, "pose.orientation")
        with pytest.raises(InvalidInputError) as info:
            s.step(np.ones((3, 4), dtype=np.float32), LOOK_X)  # not the camera's size
        assert info.value.status == 422


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_unsupported_option_for_llm_without_endpoints(server: Server, transport: str) -> None:
    with _client(server, transport) as c, pytest.raises(UnsupportedOptionError) as info:
        c.session("a bed", CAMERA, reasoner="llm")
    assert (info.value.status, info.value.type) == (422, "urn:sgnav:problem:unsupported-option")


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_too_many_sessions(start_server: Any, transport: str) -> None:
    one = start_server(SESSION__MAX_SESSIONS="1")
    with _client(one, transport, retry=NO_RETRY) as c, c.session("a bed", CAMERA):
        with pytest.raises(TooManySessionsError) as info:
            c.session("a chair", CAMERA)
        assert info.value.status == 429 and info.value.retry_after_s == 1.0


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_session_failed_when_the_actor_crashes_and_others_carry_on(server: Server, transport: str) -> None:
    with _client(server, transport) as c, c.session("a bed", CAMERA) as bad, c.session("a bed", CAMERA) as good:
        with pytest.raises(SessionFailedError) as info:
            bad.step(flat_depth(), LOOK_X, [det(PANIC_LABEL)])
        assert info.value.status == 500
        # The panic's text is in the server's log under an incident id; the client gets the id.
        detail = info.value.problem.detail
        assert "fault injection" not in detail
        found = re.search(r"incident ([0-9a-f]{16})", detail)
        assert found, detail
        log = server.log()
        assert found.group(1) in log and "fault injection" in log
        with pytest.raises(SessionFailedError):
            bad.step(flat_depth(), LOOK_X)  # failed for good: open a new session
        assert isinstance(good.step(flat_depth(), LOOK_X, [det()]), Decision)


def test_client_side_checks_run_before_sending(server: Server) -> None:
    with Client(server.url) as c, c.session("a bed", CAMERA) as s:
        with pytest.raises(InvalidDetectionError) as info:
            s.step(flat_depth(), LOOK_X, [{"label": "bed", "score": 0.9, "bbox": [0, 0, 161, 10]}])
        assert info.value.field == "detections[0].bbox"
        assert s.info().frames == 0, "nothing reached the server"


# --- Mapping without a server ------------------------------------------------------------


def documented_slugs() -> dict[str, int]:
    """The slugs and statuses openapi.yaml's description lists (`slug (status...)`)."""
    spec = (Path(__file__).resolve().parents[3] / "openapi.yaml").read_text()
    listed = spec.split("urn:sgnav:problem:<slug>`:", 1)[1].split("\n  license:", 1)[0]
    listed = " ".join(listed.split())
    return {m[0]: int(m[1]) for m in re.findall(r"(?:^|[,:] )([a-z]+(?:-[a-z]+)*) \((\d{3})", listed)}


def test_every_documented_slug_has_its_class() -> None:
    slugs = documented_slugs()
    assert len(slugs) >= 19, slugs
    documented = set(slugs)
    classes = errors.problem_classes()
    assert set(classes) == documented == set(SLUG_STATUS)
    assert len(set(classes.values())) == len(documented)
    for slug, cls in classes.items():
        status, title = SLUG_STATUS[slug]
        assert status == slugs[slug], f"{slug}: openapi.yaml says {slugs[slug]}"
        e = problem_error(Problem(type=f"urn:sgnav:problem:{slug}", title=title, status=status, detail="d"))
        assert type(e) is cls and e.slug == slug and e.status == status


def test_unknown_problem_types_raise_the_base_class_and_keep_extra_fields() -> None:
    problem = Problem.from_json(
        {"type": "urn:sgnav:problem:brand-new", "title": "t", "status": 418, "detail": "d", "hint": "x"}
    )
    assert problem.extra == {"hint": "x"}
    e = problem_error(problem)
    assert type(e) is ProblemError and e.status == 418 and e.slug == ""


class FakeRpcError(grpc.RpcError):
    def __init__(self, code: grpc.StatusCode, details: str, metadata: tuple[tuple[str, str], ...]) -> None:
        self._code, self._details, self._metadata = code, details, metadata

    def code(self) -> grpc.StatusCode:
        return self._code

    def details(self) -> str:
        return self._details

    def trailing_metadata(self) -> tuple[tuple[str, str], ...]:
        return self._metadata


@pytest.mark.parametrize("slug", sorted(SLUG_STATUS))
def test_grpc_status_with_problem_metadata_maps_to_the_class(slug: str) -> None:
    md = (("sgnav-problem-type", f"urn:sgnav:problem:{slug}"), ("sgnav-problem-field", "pose"), ("retry-after", "2"))
    e = status_error(FakeRpcError(grpc.StatusCode.UNAVAILABLE, "why", md), "Call")
    assert isinstance(e, errors.problem_classes()[slug])
    assert isinstance(e, ProblemError)
    assert (e.status, e.detail, e.field, e.retry_after_s) == (SLUG_STATUS[slug][0], "why", "pose", 2.0)


def test_grpc_status_without_metadata() -> None:
    e = status_error(FakeRpcError(grpc.StatusCode.UNAVAILABLE, "connection refused", ()), "Call")
    assert isinstance(e, errors.SgnavConnectionError) and e.retryable
    e = status_error(FakeRpcError(grpc.StatusCode.OUT_OF_RANGE, "message too large", ()), "Call")
    assert isinstance(e, PayloadTooLargeError) and e.status == 413
    e = status_error(FakeRpcError(grpc.StatusCode.PERMISSION_DENIED, "no", ()), "Call")
    assert type(e) is ProblemError and e.status == 403


def test_decisions_parse_leniently() -> None:
    d = Decision.from_json(
        {
            "seq": 3, "step": 3, "action": "turn_left", "waypoint": None, "path": [], "mode": "explore",
            "target": {"kind": "none", "reason": "r", "new_target_field": 1},
            "explanation": {"summary": "s", "subgraphs": []}, "frontiers": [],
            "timings_ms": {"decode": 1.0, "total": 2.0}, "brand_new": {"x": 1},
        }
    )  # fmt: skip
    assert d.seq == 3 and d.extra == {"brand_new": {"x": 1}}
    assert d.target.extra == {"new_target_field": 1}
    assert d.timings_ms.total == 2.0 and d.timings_ms.graph == 0.0 and d.goal_candidate is None
