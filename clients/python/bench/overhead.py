"""Client overhead and transport throughput against a running sgnav server.

1. Overhead per step: ``Session.step`` (encode depth to png16_mm, masks to RLE, JSON,
   POST, parse the decision) against raw ``requests`` posting the same frame's body,
   encoded beforehand, to another session on the same server. The two alternate frame
   by frame, so both see the same server and the same work; the overhead is the
   difference of the median latencies. The client's encode and parse stages are timed
   on their own as well.
2. Throughput: frames per second of one session driven by ``Session.step`` over HTTP
   and over gRPC (one ``Navigate`` stream), sequentially, with the same frames.

Frames: the synthetic box room seen by a robot turning in place (160 x 120 by default),
with its detections (boxes and masks), rendered before any timing starts.

    python3 clients/python/bench/overhead.py --url http://127.0.0.1:8080 --frames 200
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import requests

from sgnav_client import Camera, Client, Decision, Detection, Pose
from sgnav_client._encoding import build_frame
from sgnav_client._http import frame_body
from sgnav_client.synthetic import BoxRoom, Robot


@dataclass(frozen=True)
class Frame:
    depth_m: np.ndarray
    pose: Pose
    detections: list[Detection]


def render_frames(camera: Camera, count: int) -> list[Frame]:
    room, robot = BoxRoom(), Robot()
    frames = []
    for i in range(count):
        robot.yaw_rad = i * math.radians(30)
        depth_m, instance = room.render(camera, robot.pose())
        frames.append(Frame(depth_m, robot.pose(), room.detections(instance)))
    return frames


def ms(seconds: float) -> float:
    return seconds * 1000.0


def overhead(url: str, camera: Camera, frames: list[Frame]) -> dict[str, float]:
    raw_http = requests.Session()
    headers = {"Content-Type": "application/json", "Accept": "application/json"}
    with Client(url) as client, client.session("a bed", camera, policy="fbe") as via_client:
        created = raw_http.post(
            f"{url}/v1/sessions",
            data=json.dumps({"goal": "a bed", "camera": camera.to_json(), "options": {"policy": "fbe"}}),
            headers=headers,
        )
        created.raise_for_status()
        raw_id = created.json()["session_id"]
        bodies = [
            frame_body(
                build_frame(
                    seq=i + 1, timestamp_s=float(i), pose=f.pose, depth=f.depth_m, detections=f.detections,
                    rgb=None, width=camera.width, height=camera.height, depth_encoding="png16_mm",
                )
            )
            for i, f in enumerate(frames)
        ]  # fmt: skip
        raw_s, client_s, encode_s, parse_s = [], [], [], []
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            resp = raw_http.post(f"{url}/v1/sessions/{raw_id}/frames", data=bodies[i], headers=headers)
            body = resp.content
            t1 = time.perf_counter()
            via_client.step(f.depth_m, f.pose, f.detections, timestamp_s=float(i))
            t2 = time.perf_counter()
            assert resp.status_code == 200, resp.text
            raw_s.append(t1 - t0)
            client_s.append(t2 - t1)
            # The client's own work, timed alone: encoding and parsing.
            t3 = time.perf_counter()
            frame_body(
                build_frame(
                    seq=i + 1, timestamp_s=float(i), pose=f.pose, depth=f.depth_m, detections=f.detections,
                    rgb=None, width=camera.width, height=camera.height, depth_encoding="png16_mm",
                )
            )  # fmt: skip
            t4 = time.perf_counter()
            Decision.from_json(json.loads(body))
            t5 = time.perf_counter()
            encode_s.append(t4 - t3)
            parse_s.append(t5 - t4)
        raw_http.delete(f"{url}/v1/sessions/{raw_id}")
    return {
        "raw_median_ms": ms(statistics.median(raw_s)),
        "client_median_ms": ms(statistics.median(client_s)),
        "overhead_median_ms": ms(statistics.median(client_s) - statistics.median(raw_s)),
        "encode_median_ms": ms(statistics.median(encode_s)),
        "parse_median_ms": ms(statistics.median(parse_s)),
        "body_bytes_median": float(statistics.median(len(b) for b in bodies)),
    }


def throughput(url: str, camera: Camera, frames: list[Frame], transport: str) -> float:
    with Client(url, transport=transport) as client, client.session("a bed", camera, policy="fbe") as s:
        s.step(frames[0].depth_m, frames[0].pose, frames[0].detections)  # connection / stream warm-up
        started = time.perf_counter()
        for i, f in enumerate(frames):
            s.step(f.depth_m, f.pose, f.detections, timestamp_s=float(i))
        return len(frames) / (time.perf_counter() - started)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080")
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--rounds", type=int, default=3, help="throughput runs per transport, alternating")
    args = parser.parse_args(argv)

    camera = Camera(width=args.width, height=args.height, hfov_deg=79.0)
    frames = render_frames(camera, args.frames)
    result: dict[str, Any] = {"frames": args.frames, "image": f"{args.width}x{args.height}"}
    result.update(overhead(args.url, camera, frames))
    rates: dict[str, list[float]] = {"http": [], "grpc": []}
    for _ in range(args.rounds):
        for transport in ("http", "grpc"):
            rates[transport].append(throughput(args.url, camera, frames, transport))
    for transport, values in rates.items():
        result[f"{transport}_frames_per_s_median"] = statistics.median(values)
        result[f"{transport}_frames_per_s_runs"] = [round(v, 1) for v in values]
    for key, value in result.items():
        print(f"{key:>28}: {value:.3f}" if isinstance(value, float) else f"{key:>28}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
