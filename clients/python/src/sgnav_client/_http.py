"""The HTTP JSON transport (``openapi.yaml``) over one shared ``requests.Session``."""

from __future__ import annotations

import base64
import json
from typing import Any
from urllib.parse import quote

import requests
from requests.adapters import HTTPAdapter

from . import _png
from ._encoding import WireFrame
from ._transport import CreateRequest
from .errors import ProblemError, SgnavConnectionError, SgnavError, problem_error
from .types import Decision, MapImage, Problem, SceneGraph, SessionInfo

_JSON = "application/json"


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def frame_body(frame: WireFrame) -> bytes:
    """The ``Frame`` JSON body of ``POST /v1/sessions/{id}/frames``."""
    detections: list[dict[str, Any]] = []
    for d in frame.detections:
        det: dict[str, Any] = {"label": d.label, "score": d.score}
        if d.bbox is not None:
            det["bbox"] = list(d.bbox)
        if d.mask is not None:
            det["mask"] = {"size": list(d.mask.size), "counts": list(d.mask.counts)}
        detections.append(det)
    body: dict[str, Any] = {
        "seq": frame.seq,
        "timestamp_s": frame.timestamp_s,
        "pose": {"position": list(frame.position), "orientation": list(frame.orientation)},
        "depth": {"encoding": frame.depth.encoding, "data": _b64(frame.depth.data)},
        "detections": detections,
    }
    if frame.rgb is not None:
        body["rgb"] = {"encoding": frame.rgb.encoding, "data": _b64(frame.rgb.data)}
    # NaN and infinities are written bare; the server reads them as "not a finite
    # number" and answers 422 naming the field, the same as over gRPC.
    return json.dumps(body, separators=(",", ":")).encode("utf-8")


def _retry_after_s(resp: requests.Response) -> float | None:
    value = resp.headers.get("Retry-After")
    if value is None:
        return None
    try:
        return float(value)
    except ValueError:
        return None  # an HTTP date: not sent by sgnav; fall back to the policy default


def problem_from_response(resp: requests.Response) -> ProblemError:
    """The exception for an error response: its problem body when it has one, else a
    generic problem with the status and the start of the body."""
    problem: Problem | None = None
    content_type = resp.headers.get("Content-Type", "")
    if "json" in content_type:
        try:
            obj = resp.json()
        except ValueError:
            obj = None
        if isinstance(obj, dict) and "type" in obj:
            problem = Problem.from_json(obj)
    if problem is None:
        problem = Problem(
            type="about:blank",
            title=resp.reason or "",
            status=resp.status_code,
            detail=resp.text[:500],
        )
    return problem_error(problem, retry_after_s=_retry_after_s(resp))


class HttpTransport:
    """One attempt per call; see :mod:`sgnav_client._transport`."""

    def __init__(
        self,
        base_url: str,
        *,
        api_key: str | None,
        timeout_s: float,
        http_session: requests.Session | None = None,
        pool_size: int = 32,
    ) -> None:
        self._base = base_url.rstrip("/")
        self._timeout_s = timeout_s
        self._owns_session = http_session is None
        if http_session is None:
            http_session = requests.Session()
            adapter = HTTPAdapter(pool_connections=1, pool_maxsize=pool_size)
            http_session.mount("http://", adapter)
            http_session.mount("https://", adapter)
        self._http = http_session
        self._headers = {"Accept": f"{_JSON}, application/problem+json"}
        if api_key is not None:
            self._headers["Authorization"] = f"Bearer {api_key}"

    def _url(self, path: str) -> str:
        return self._base + path

    def request(self, method: str, path: str, body: bytes | None = None) -> requests.Response:
        """Sends one request; raises the problem of a 4xx/5xx answer."""
        headers = dict(self._headers)
        if body is not None:
            headers["Content-Type"] = _JSON
        try:
            resp = self._http.request(
                method, self._url(path), data=body, headers=headers, timeout=self._timeout_s
            )
        except (
            requests.ConnectionError,
            requests.Timeout,
            requests.exceptions.ChunkedEncodingError,
        ) as e:
            raise SgnavConnectionError(f"{method} {path}: {e}", retryable=True) from e
        except requests.RequestException as e:
            raise SgnavConnectionError(f"{method} {path}: {e}", retryable=False) from e
        if resp.status_code >= 400:
            raise problem_from_response(resp)
        return resp

    def _json(self, method: str, path: str, body: bytes | None = None) -> Any:
        resp = self.request(method, path, body)
        try:
            return resp.json()
        except ValueError as e:
            raise SgnavError(f"{method} {path}: the server's answer is not JSON") from e

    @staticmethod
    def _path(session_id: str, tail: str = "") -> str:
        return f"/v1/sessions/{quote(session_id, safe='')}{tail}"

    def create_session(self, request: CreateRequest) -> SessionInfo:
        body: dict[str, Any] = {"goal": request.goal, "camera": request.camera.to_json()}
        if request.agent is not None:
            body["agent"] = request.agent.to_json()
        if request.options:
            body["options"] = request.options
        raw = json.dumps(body, separators=(",", ":")).encode("utf-8")
        return SessionInfo.from_json(self._json("POST", "/v1/sessions", raw))

    def get_session(self, session_id: str) -> SessionInfo:
        return SessionInfo.from_json(self._json("GET", self._path(session_id)))

    def list_sessions(self) -> list[SessionInfo]:
        obj = self._json("GET", "/v1/sessions")
        return [SessionInfo.from_json(s) for s in obj.get("sessions") or ()]

    def delete_session(self, session_id: str) -> None:
        self.request("DELETE", self._path(session_id))

    def frames(self, session_id: str) -> HttpFrames:
        return HttpFrames(self, self._path(session_id, "/frames"))

    def graph(self, session_id: str) -> SceneGraph:
        return SceneGraph.from_json(self._json("GET", self._path(session_id, "/graph")))

    def map_image(self, session_id: str) -> MapImage:
        resp = self.request("GET", self._path(session_id, "/map.png"))
        try:
            return MapImage(
                image=_png.decode_u8(resp.content),
                origin_x_m=float(resp.headers["x-sgnav-origin-x-m"]),
                origin_y_m=float(resp.headers["x-sgnav-origin-y-m"]),
                cell_m=float(resp.headers["x-sgnav-cell-m"]),
            )
        except (KeyError, ValueError) as e:  # PngError is a ValueError
            raise SgnavError(f"map.png answer is unusable: {e}") from e

    def close(self) -> None:
        if self._owns_session:
            self._http.close()


class HttpFrames:
    """``POST /v1/sessions/{id}/frames``; safe to call from several threads."""

    def __init__(self, transport: HttpTransport, path: str) -> None:
        self._transport = transport
        self._path = path

    def prepare(self, frame: WireFrame) -> bytes:
        return frame_body(frame)

    def submit(self, prepared: bytes, seq: int) -> Decision:
        resp = self._transport.request("POST", self._path, prepared)
        try:
            return Decision.from_json(resp.json())
        except ValueError as e:
            raise SgnavError(f"frame {seq}: the server's answer is not a decision") from e

    def close(self) -> None:
        pass
