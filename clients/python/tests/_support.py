"""Shared test support: the real sgnav server on a free port, a metrics reader, a
cuttable TCP proxy, and frame helpers. The binary is ``$SGNAV_BIN`` (relative paths
are taken from the repository root), by default ``target/debug/sgnav``."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import requests

from sgnav_client import Pose

REPO_ROOT = Path(__file__).resolve().parents[3]
CAMERA = {"width": 160, "height": 120, "hfov_deg": 79.0}
STALL_LABEL = "__sgnav_fault_injection_stall__"  # src/session/actor.rs: holds the frame 400 ms
PANIC_LABEL = "__sgnav_fault_injection_panic__"  # src/session/actor.rs: the actor panics


def sgnav_bin() -> Path:
    value = os.environ.get("SGNAV_BIN", "target/debug/sgnav")
    path = Path(value)
    return path if path.is_absolute() else REPO_ROOT / path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """One ``sgnav serve`` process; ``config`` maps ``SECTION__KEY`` to a value."""

    def __init__(self, config: dict[str, str]) -> None:
        self.config = config
        self.port = 0
        self.proc: subprocess.Popen[bytes] | None = None
        self._log = tempfile.NamedTemporaryFile(prefix="sgnav-", suffix=".log", delete=False)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def log(self) -> str:
        return Path(self._log.name).read_text(errors="replace")[-4000:]

    def start(self) -> Server:
        binary = sgnav_bin()
        if not binary.exists():
            pytest.fail(f"server binary {binary} not found; build it or set SGNAV_BIN")
        # A free port can be taken between our probe and the server's bind: try a few.
        for _attempt in range(3):
            self.port = free_port()
            env = dict(os.environ)
            env.update({f"SGNAV__{k}": v for k, v in self.config.items()})
            env["SGNAV__SERVER__LISTEN"] = f"127.0.0.1:{self.port}"
            env.setdefault("SGNAV__LOG__FILTER", "warn")
            # The default durable store, in a directory of this server's own.
            env.setdefault("SGNAV__STORAGE__URL", f"sqlite://{tempfile.mkdtemp(prefix='sgnav-data-')}/sgnav.db")
            self.proc = subprocess.Popen(
                [str(binary), "serve"], env=env, stdout=self._log, stderr=subprocess.STDOUT
            )
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and self.proc.poll() is None:
                try:
                    if requests.get(self.url + "/healthz", timeout=0.5).status_code == 200:
                        return self
                except requests.RequestException:
                    time.sleep(0.02)
            self.stop()
        pytest.fail(f"sgnav did not start:\n{self.log()}")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)

    def metric(self, name: str, **labels: str) -> float:
        """The value of sample ``name`` with exactly these labels (0 when absent)."""
        text = requests.get(self.url + "/metrics", timeout=5).text
        for line in text.splitlines():
            m = re.match(r"^([a-zA-Z_:][\w:]*)(\{[^}]*\})?\s+(\S+)$", line)
            if not m or m.group(1) != name:
                continue
            found = dict(re.findall(r'(\w+)="([^"]*)"', m.group(2) or ""))
            if found == labels:
                return float(m.group(3))
        return 0.0

    def wait_metric(self, name: str, at_least: float, timeout_s: float = 10.0, **labels: str) -> None:
        """Polls ``/metrics`` until the sample reaches ``at_least`` (bounded)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.metric(name, **labels) >= at_least:
                return
            time.sleep(0.005)
        pytest.fail(f"{name}{labels} did not reach {at_least} within {timeout_s} s")

    def decoded_frames(self) -> float:
        """Frames admitted and decoded so far: the registry observes the decode stage
        right before it hands a frame to the session's actor."""
        return self.metric("sgnav_stage_duration_seconds_count", stage="decode")

    def wait_decoded(self, at_least: int) -> None:
        self.wait_metric("sgnav_stage_duration_seconds_count", at_least, stage="decode")

    def wait_listener_closed(self, timeout_s: float = 10.0) -> None:
        """Waits until new connections are refused: the server closes its listener
        only after it has started draining."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.5).close()
            except OSError:
                return
            time.sleep(0.002)
        pytest.fail("the server kept accepting connections")


class TcpProxy:
    """Forwards 127.0.0.1:``port`` to the server; :meth:`cut` drops every live
    connection at once, as a network failure would, and keeps accepting new ones."""

    def __init__(self, target_port: int) -> None:
        self._target = target_port
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = int(self._listener.getsockname()[1])
        self._lock = threading.Lock()
        self._live: list[socket.socket] = []
        self.accepted = 0
        self.upstream_bytes = 0  # bytes forwarded from clients to the server
        threading.Thread(target=self._accept, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            try:
                upstream = socket.create_connection(("127.0.0.1", self._target))
            except OSError:
                client.close()
                continue
            with self._lock:
                self.accepted += 1
                self._live += [client, upstream]
            for a, b, up in ((client, upstream, True), (upstream, client, False)):
                threading.Thread(target=self._pump, args=(a, b, up), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket, upstream: bool) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
                if upstream:
                    with self._lock:
                        self.upstream_bytes += len(data)
        except OSError:
            pass
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def wait_upstream_bytes(self, at_least: int, timeout_s: float = 10.0) -> None:
        """Waits (bounded) until ``at_least`` bytes have been forwarded to the server."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self.upstream_bytes >= at_least:
                    return
            time.sleep(0.001)
        pytest.fail(f"fewer than {at_least} bytes went upstream within {timeout_s} s")

    def cut(self) -> None:
        with self._lock:
            live, self._live = self._live, []
        for s in live:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()

    def close(self) -> None:
        self._listener.close()
        self.cut()


def flat_depth(value_m: float = 2.5) -> np.ndarray:
    """A constant depth image for the standard test camera."""
    return np.full((CAMERA["height"], CAMERA["width"]), value_m, dtype=np.float32)


LOOK_X = Pose(position=(0.0, 0.0, 0.88), orientation=(-0.5, 0.5, -0.5, 0.5))  # camera looking along +x


def det(label: str = "bed") -> dict[str, object]:
    return {"label": label, "score": 0.9, "bbox": [60, 40, 100, 80]}


class HeldRequest:
    """An HTTP/1.1 request whose headers are sent with ``Expect: 100-continue`` and
    whose body is held back. The constructor returns once the server has answered
    ``100 Continue``, which hyper does when the handler starts reading the body: for
    ``POST .../frames`` the frame has then been admitted (it holds one of the
    session's mailbox places). :meth:`release` sends the body and returns the answer."""

    def __init__(self, url: str, method: str, path: str, body: bytes, headers: dict[str, str] | None = None) -> None:
        from urllib.parse import urlsplit

        parts = urlsplit(url)
        self._body = body
        self._sock = socket.create_connection((parts.hostname, parts.port), timeout=30)
        fields = "".join(
            f"{k}: {v}\r\n"
            for k, v in (headers or {"Content-Type": "application/json"}).items()
            if k.lower() not in ("content-length", "connection", "host")
        )
        head = (
            f"{method} {path} HTTP/1.1\r\nHost: {parts.netloc}\r\n{fields}"
            f"Content-Length: {len(body)}\r\nExpect: 100-continue\r\nConnection: close\r\n\r\n"
        )
        self._sock.sendall(head.encode("ascii"))
        interim = b""
        while not interim.endswith(b"\r\n\r\n"):
            chunk = self._sock.recv(1)
            if not chunk:
                raise AssertionError(f"connection closed before 100 Continue: {interim!r}")
            interim += chunk
        if not interim.startswith(b"HTTP/1.1 100"):
            raise AssertionError(f"expected 100 Continue, got {interim!r}")

    def release(self) -> tuple[int, str, dict[str, str], bytes]:
        """Sends the body; returns status, reason, headers (lower-case names) and body."""
        self._sock.sendall(self._body)
        raw = b""
        while chunk := self._sock.recv(65536):
            raw += chunk
        self._sock.close()
        head, _, content = raw.partition(b"\r\n\r\n")
        status_line, *lines = head.decode("latin-1").split("\r\n")
        _version, status, reason = (status_line.split(" ", 2) + [""])[:3]
        headers = {k.lower(): v for k, v in (line.split(": ", 1) for line in lines)}
        return int(status), reason, headers, content


def hold_frame(url: str, session_id: str, seq: int, label: str = "bed") -> HeldRequest:
    """Admits frame ``seq`` of ``session_id`` and holds its body (see HeldRequest)."""
    from sgnav_client import Camera
    from sgnav_client._encoding import build_frame
    from sgnav_client._http import frame_body

    camera = Camera(**CAMERA)  # type: ignore[arg-type]
    frame = build_frame(
        seq=seq, timestamp_s=0.0, pose=LOOK_X, depth=flat_depth(), detections=[det(label)], rgb=None,
        width=camera.width, height=camera.height, depth_encoding="png16_mm",
    )  # fmt: skip
    return HeldRequest(url, "POST", f"/v1/sessions/{session_id}/frames", frame_body(frame))
