"""Retries against the real server: 429s honoured with Retry-After, lost connections
re-sent with the same seq, and a re-sent seq answered with the identical decision.

Ordering uses explicit signals, not sleeps: the server admits a frame (takes one of
its session's mailbox places) before reading the body and answers ``100 Continue``
when it starts reading it, so a frame whose body is held keeps its place for as long
as the test wants (``_support.HeldRequest``); the proxy counts the bytes it forwards."""

from __future__ import annotations

import threading
from typing import Any

import pytest

from _support import CAMERA, LOOK_X, STALL_LABEL, HeldRequest, Server, det, flat_depth, hold_frame
from sgnav_client import Client, Decision, RetryEvent, RetryPolicy, SessionBusyError, Session

TRANSPORTS = ["http", "grpc"]


class Background:
    """Runs ``session.step`` in a thread and keeps its result or error."""

    def __init__(self, session: Session, label: str = "bed") -> None:
        self.result: Decision | None = None
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(session, label), daemon=True)
        self._thread.start()

    def _run(self, session: Session, label: str) -> None:
        try:
            self.result = session.step(flat_depth(), LOOK_X, [det(label)])
        except BaseException as e:  # noqa: BLE001 - reported by join()
            self.error = e

    def join(self) -> Decision:
        self._thread.join(timeout=30)
        assert not self._thread.is_alive(), "step did not return"
        if self.error is not None:
            raise self.error
        assert self.result is not None
        return self.result


def _fill_mailbox(busy: Server, session_id: str) -> list[HeldRequest]:
    """With ``mailbox_capacity = 1`` a session admits two frames at once. Frames 1 and
    2 are admitted and their bodies held, so both places stay taken until released."""
    return [hold_frame(busy.url, session_id, seq) for seq in (1, 2)]


def _release(held: list[HeldRequest]) -> list[int]:
    return [h.release()[0] for h in held]


@pytest.fixture
def busy(start_server: Any) -> Server:
    return start_server(SESSION__MAILBOX_CAPACITY="1")  # type: ignore[no-any-return]


def test_http_session_busy_is_retried_after_retry_after(busy: Server) -> None:
    events: list[RetryEvent] = []
    statuses: list[int] = []

    def on_retry(event: RetryEvent) -> None:
        events.append(event)
        statuses.extend(_release(held))  # the places free up while the client waits

    with Client(busy.url, retry=RetryPolicy(on_retry=on_retry)) as c, c.session("a bed", CAMERA) as s:
        held = _fill_mailbox(busy, s.session_id)
        third = c.attach(s.session_id, next_seq=3).step(flat_depth(), LOOK_X, [det()])
        assert third.seq == 3
        assert s.info().frames == 3
    assert statuses == [200, 200]
    assert [(e.reason, e.attempt, e.seq, e.delay_s) for e in events] == [("session-busy", 1, 3, 1.0)]
    assert isinstance(events[0].error, SessionBusyError)
    assert busy.metric("sgnav_rejected_inputs_total", problem="session-busy", transport="http") == 1


def test_http_session_busy_is_raised_when_retries_are_off(busy: Server) -> None:
    with Client(busy.url, retry=RetryPolicy(max_attempts=1)) as c, c.session("a bed", CAMERA) as s:
        held = _fill_mailbox(busy, s.session_id)
        with pytest.raises(SessionBusyError) as info:
            c.attach(s.session_id, next_seq=3).step(flat_depth(), LOOK_X)
        assert (info.value.status, info.value.retry_after_s) == (429, 1.0)
        assert _release(held) == [200, 200]


def test_grpc_in_band_session_busy_is_retried(busy: Server) -> None:
    """Over gRPC the refusal comes in-band on the stream (no Retry-After there: the
    policy's default applies) and the same frame is sent again on the same stream."""
    events: list[RetryEvent] = []
    statuses: list[int] = []

    def on_retry(event: RetryEvent) -> None:
        events.append(event)
        statuses.extend(_release(held))

    with Client(busy.url) as http, http.session("a bed", CAMERA) as s:
        held = _fill_mailbox(busy, s.session_id)
        with Client(busy.url, transport="grpc", retry=RetryPolicy(on_retry=on_retry)) as g:
            third = g.attach(s.session_id, next_seq=3).step(flat_depth(), LOOK_X)
        assert third.seq == 3
    assert statuses == [200, 200]
    assert [(e.reason, e.seq, e.delay_s) for e in events] == [("session-busy", 3, 1.0)]
    assert busy.metric("sgnav_rejected_inputs_total", problem="session-busy", transport="grpc") == 1


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_too_many_sessions_is_retried_until_a_slot_frees(start_server: Any, transport: str) -> None:
    one = start_server(SESSION__MAX_SESSIONS="1")
    with Client(one.url, transport=transport) as c:
        first = c.session("a bed", CAMERA)
        events: list[RetryEvent] = []

        def free_a_slot(event: RetryEvent) -> None:
            events.append(event)
            first.close()  # the retry after Retry-After then finds room

        waiting = Client(one.url, transport=transport, retry=RetryPolicy(on_retry=free_a_slot))
        with waiting, waiting.session("a chair", CAMERA) as second:
            assert second.step(flat_depth(), LOOK_X).seq == 1
    assert [(e.reason, e.attempt, e.delay_s, e.seq) for e in events] == [("too-many-sessions", 1, 1.0, None)]


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_connection_loss_mid_frame_re_sends_the_same_seq(server: Server, proxy: Any, transport: str) -> None:
    """The link is cut right after frame 3 went through it; the stall label keeps the
    server busy on it for 400 ms, so its answer cannot have come back. The client
    reconnects and re-sends seq 3; the server then has processed seq 3 exactly once
    (the re-sent copy is replayed, or processed if the first was lost)."""
    link = proxy(server)
    events: list[RetryEvent] = []
    with Client(link.url, transport=transport, retry=RetryPolicy(on_retry=events.append)) as c:
        with c.session("a bed", CAMERA) as s:
            first, second = s.step(flat_depth(), LOOK_X), s.step(flat_depth(), LOOK_X)
            mark = link.upstream_bytes
            in_flight = Background(s, STALL_LABEL)
            link.wait_upstream_bytes(mark + 1)
            link.cut()
            third = in_flight.join()
            info = s.info()
            fourth = s.step(flat_depth(), LOOK_X)
    assert [d.seq for d in (first, second, third, fourth)] == [1, 2, 3, 4]
    assert [(e.reason, e.seq) for e in events][:1] == [("connection", 3)], events
    assert (info.frames, info.last_seq) == (3, 3), "seq 3 was processed once"
    assert link.accepted >= 2, "the client reconnected"


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_re_sending_a_seq_returns_the_identical_decision(server: Server, transport: str) -> None:
    with Client(server.url, transport=transport) as c, c.session("a bed", CAMERA) as s:
        sent = [s.step(flat_depth(), LOOK_X, [det()], timestamp_s=float(i)) for i in range(3)]
        again = c.attach(s.session_id, next_seq=3).step(flat_depth(), LOOK_X, [det()], timestamp_s=2.0)
        assert again == sent[2]
        assert s.step(flat_depth(), LOOK_X).seq == 4
        assert [d.seq for d in s.decisions()] == [1, 2, 3, 4]


def test_retry_policy_rejects_zero_attempts() -> None:
    with pytest.raises(ValueError):
        RetryPolicy(max_attempts=0)
