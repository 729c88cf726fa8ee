"""A fleet of robots, one thread each, sharing one server and one ``Client``.

Each robot starts at its own place in its own copy of the synthetic box room, opens
its own session and drives it to ``stop`` or the step budget; the script prints one
line per robot and the fleet's frames per second.

    python3 examples/python/fleet.py --url http://127.0.0.1:8080 --robots 10
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from dataclasses import dataclass

from sgnav_client import Camera, Client, SgnavError
from sgnav_client.synthetic import BoxRoom, Robot

CAMERA = Camera(width=160, height=120, hfov_deg=79.0)


@dataclass
class Outcome:
    robot: int
    steps: int = 0
    last_action: str = ""
    distance_m: float | None = None
    error: str | None = None


def drive(client: Client, index: int, max_steps: int, outcome: Outcome) -> None:
    room = BoxRoom()
    # Starts spread over the free west half of the room, facing different ways.
    robot = Robot(x_m=-2.4 + 0.3 * (index % 5), y_m=-1.8 + 0.9 * (index // 5), yaw_rad=index * math.pi / 5)
    try:
        with client.session("a bed", CAMERA, policy="fbe", max_steps=max_steps) as session:
            for _ in range(max_steps):
                depth_m, instance = room.render(CAMERA, robot.pose())
                decision = session.step(depth_m, robot.pose(), room.detections(instance))
                outcome.steps, outcome.last_action = decision.step, decision.action
                if decision.action == "stop":
                    if decision.goal_candidate is not None:
                        outcome.distance_m = decision.goal_candidate.distance_m
                    break
                robot.apply(decision.action, room)
    except SgnavError as e:
        outcome.error = f"{type(e).__name__}: {e}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080")
    parser.add_argument("--transport", choices=["http", "grpc"], default="http")
    parser.add_argument("--robots", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=60)
    args = parser.parse_args(argv)

    outcomes = [Outcome(i) for i in range(args.robots)]
    started = time.monotonic()
    with Client(args.url, transport=args.transport) as client:
        threads = [
            threading.Thread(target=drive, args=(client, i, args.max_steps, outcomes[i]), name=f"robot-{i}")
            for i in range(args.robots)
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    elapsed_s = time.monotonic() - started
    for o in outcomes:
        if o.error is not None:
            print(f"robot {o.robot}: failed: {o.error}")
        elif o.distance_m is not None:
            print(f"robot {o.robot}: stop after {o.steps} steps, {o.distance_m:.2f} m from the bed")
        else:
            print(f"robot {o.robot}: {o.last_action} after {o.steps} steps")
    frames = sum(o.steps for o in outcomes)
    print(f"{args.robots} robots, {frames} frames in {elapsed_s:.2f} s ({frames / elapsed_s:.0f} frames/s)")
    return 1 if any(o.error for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
