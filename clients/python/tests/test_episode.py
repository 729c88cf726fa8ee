"""Full episodes in the scripted box room over both transports, against the real server."""

from __future__ import annotations

import numpy as np
import pytest

from _support import CAMERA, LOOK_X, Server, det, flat_depth
from sgnav_client import Camera, Client, Decision, MapImage, SceneGraph
from sgnav_client.synthetic import BoxRoom, Robot
from sgnav_client.types import ACTIONS, MODES

MAX_STEPS = 60


def _run_episode(client: Client) -> tuple[list[Decision], list[Decision], MapImage, SceneGraph]:
    camera = Camera(**CAMERA)  # type: ignore[arg-type]
    room, robot = BoxRoom(), Robot()
    received: list[Decision] = []
    with client.session("a bed", camera, policy="fbe", max_steps=MAX_STEPS) as session:
        assert session.next_seq == 1
        for _ in range(MAX_STEPS + 5):  # the server stops at max_steps at the latest
            depth, instance = room.render(camera, robot.pose())
            decision = session.step(depth, robot.pose(), room.detections(instance))
            received.append(decision)
            if decision.action == "stop":
                break
            robot.apply(decision.action, room)
        history = session.decisions()
        return received, history, session.map(), session.graph()


def _assert_well_formed(decisions: list[Decision]) -> None:
    assert decisions, "no decision"
    assert decisions[-1].action == "stop", "the episode ends with stop (goal or step budget)"
    assert len(decisions) <= MAX_STEPS
    for i, d in enumerate(decisions, start=1):
        assert d.seq == i and d.step == i
        assert d.action in ACTIONS and d.mode in MODES
        assert d.target.kind in ("frontier", "object", "none") and d.target.reason
        assert d.explanation.summary
        assert d.timings_ms.total >= 0.0
        if d.waypoint is not None:
            assert len(d.waypoint) == 2 and all(np.isfinite(d.waypoint))
        assert all(len(p) == 2 for p in d.path)
        assert d.extra == {}, f"unknown fields in a decision: {sorted(d.extra)}"
    assert decisions[0].mode == "look_around"


@pytest.mark.parametrize("transport", ["http", "grpc"])
def test_box_room_episode(server: Server, transport: str) -> None:
    with Client(server.url, transport=transport) as client:
        decisions, history, map_image, graph = _run_episode(client)
    _assert_well_formed(decisions)
    assert history == decisions
    # The bed is in plain view of the start: the fbe policy finds it before the budget.
    final = decisions[-1]
    assert final.mode == "done" and final.goal_candidate is not None
    assert final.goal_candidate.label == "bed"
    assert final.goal_candidate.distance_m <= 1.0
    assert map_image.image.shape == (800, 800, 3) and map_image.image.dtype == np.uint8
    assert map_image.cell_m == pytest.approx(0.05)
    # The map is centred on the first pose (-2, -1.5); 800 cells of 5 cm around it.
    assert map_image.origin_x_m == pytest.approx(-22.0) and map_image.origin_y_m == pytest.approx(-21.5)
    # The cell whose centre is 2.5 cm north-east of the start: column 400 from the
    # left, row 400 from the bottom, i.e. row 799 - 400 = 399 from the top.
    row, col = map_image.world_to_pixel(-1.975, -1.475)
    assert (row, col) == (399, 400)
    assert map_image.pixel_to_world(row, col) == pytest.approx((-1.975, -1.475))
    assert graph.version >= 1 and {"bed", "table"} <= {n.label for n in graph.nodes if n.kind == "object"}


def test_both_transports_make_the_same_decisions(server: Server) -> None:
    with Client(server.url) as http, Client(server.url, transport="grpc") as grpc_client:
        over_http, _, _, _ = _run_episode(http)
        over_grpc, _, _, _ = _run_episode(grpc_client)
    strip = [(d.seq, d.action, d.mode, d.target.kind, d.waypoint, d.path) for d in over_http]
    assert strip == [(d.seq, d.action, d.mode, d.target.kind, d.waypoint, d.path) for d in over_grpc]


def test_png16_depth_decodes_on_the_server_as_the_raw_millimetres_do(server: Server) -> None:
    """The same frames sent as png16_mm (our PNG writer) and as u16_mm (raw bytes) must
    leave identical maps, which they do only if the server reads our PNG correctly."""
    camera = Camera(**CAMERA)  # type: ignore[arg-type]
    room = BoxRoom()
    maps = []
    for encoding in ("png16_mm", "u16_mm"):
        robot = Robot()
        with Client(server.url, depth_encoding=encoding) as client, client.session("a bed", camera) as s:
            for action in ["turn_left"] * 3 + ["move_forward"] * 2:
                depth, _ = room.render(camera, robot.pose())
                s.step(depth, robot.pose(), timestamp_s=0.0)
                robot.apply(action, room)
            maps.append(s.map().image)
    assert (maps[0] != maps[0][0, 0]).any(), "the map shows something"
    np.testing.assert_array_equal(maps[0], maps[1])


@pytest.mark.parametrize("transport", ["http", "grpc"])
def test_session_info_listing_and_close(server: Server, transport: str) -> None:
    with Client(server.url, transport=transport) as client:
        session = client.session("a toilet", CAMERA, policy="random-frontier", seed=7, agent={"radius_m": 0.2})
        session.step(flat_depth(), LOOK_X, [det("toilet")])
        info = session.info()
        assert info.session_id == session.session_id and info.state == "active"
        assert info.frames == 1 and info.last_seq == 1
        assert info.options["policy"] == "random-frontier" and info.options["seed"] == 7
        assert info.agent.radius_m == pytest.approx(0.2)
        assert info.camera.fx == pytest.approx((160 / 2) / np.tan(np.radians(79.0) / 2))
        assert session.session_id in {s.session_id for s in client.list_sessions()}
        session.close()
        session.close()  # closing twice does nothing
        assert session.session_id not in {s.session_id for s in client.list_sessions()}
