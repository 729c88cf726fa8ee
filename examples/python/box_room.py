"""A scripted robot in a synthetic box room, driven by a running sgnav server.

The room (6 x 5 m, a table in the middle, a bed against the east wall) is rendered
with numpy; every frame's depth, pose and perfect detections go to the server, and
the robot executes the action that comes back, until ``stop`` or the step budget.

    cargo run --release -- serve &
    pip install ./clients/python
    python3 examples/python/box_room.py --url http://127.0.0.1:8080 --transport grpc
"""

from __future__ import annotations

import argparse
import sys

from sgnav_client import Camera, Client
from sgnav_client.synthetic import BoxRoom, Robot


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080")
    parser.add_argument("--transport", choices=["http", "grpc"], default="http")
    parser.add_argument("--goal", default="a bed")
    parser.add_argument("--policy", default="fbe")
    parser.add_argument("--max-steps", type=int, default=60)
    args = parser.parse_args(argv)

    camera = Camera(width=160, height=120, hfov_deg=79.0)
    room, robot = BoxRoom(), Robot()
    with Client(args.url, transport=args.transport) as client:
        with client.session(args.goal, camera, policy=args.policy, max_steps=args.max_steps) as session:
            print(f"session {session.session_id} over {args.transport}: goal {args.goal!r}")
            for _ in range(args.max_steps):
                depth_m, instance = room.render(camera, robot.pose())
                decision = session.step(depth_m, robot.pose(), room.detections(instance))
                print(
                    f"seq {decision.seq:3d}  {decision.action:<12}  {decision.mode:<11}  "
                    f"robot ({robot.x_m:+.2f}, {robot.y_m:+.2f})  {decision.explanation.summary}"
                )
                if decision.action == "stop":
                    break
                if not robot.apply(decision.action, room):
                    print("          (blocked: the robot did not move)")
            found = decision.goal_candidate
            if decision.action == "stop" and found is not None:
                print(f"stopped {found.distance_m:.2f} m from the {found.label} after {decision.step} steps")
            else:
                print(f"no stop at a goal after {decision.step} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
