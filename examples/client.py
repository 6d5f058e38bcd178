#!/usr/bin/env python3
"""A fleet manager's client of the fusion-nav service, to copy from.

Uploads a map (POST /v1/maps, JSON-grid format), plans on it (POST /v1/plan), then drives
a simulated unicycle robot to the goal through a WebSocket session (/v1/sessions/ws):
`start`, then one `update` per control period, each answered by exactly one `cmd` with
the same `seq`, until `arrived`. Deletes the map at the end.

    pip install requests 'websockets>=13'
    cargo run --release &              # the service on 127.0.0.1:8080
    python3 examples/client.py http://127.0.0.1:8080 [--realtime]

Set FUSION_NAV_API_TOKEN when the server requires a bearer token.
"""

import argparse
import asyncio
import json
import math
import os
import sys

import requests
from websockets.asyncio.client import connect

DT_S = 0.1  # control period, seconds
MAX_STEPS = 3000


def room():
    """A 10 m x 6 m walled room at 0.1 m/cell with an inner wall at x = 5 m leaving a
    2.4 m gap at the bottom. Rows of '#' (blocked) and '.' (free), top row first."""
    width, height = 100, 60
    rows = []
    for row in range(height):
        y_cell = height - 1 - row
        line = ""
        for x in range(width):
            border = x in (0, width - 1) or y_cell in (0, height - 1)
            inner_wall = x in (50, 51) and y_cell >= 25
            line += "#" if border or inner_wall else "."
        rows.append(line)
    return {"rows": rows, "resolution": 0.1, "origin": [0.0, 0.0]}


def call(session, method, url, **kwargs):
    """One REST call; raises with the service's error code and message on failure."""
    response = session.request(method, url, timeout=30, **kwargs)
    if not response.ok:
        try:
            error = response.json()["error"]
            detail = f"{error['code']}: {error['message']}"
        except (ValueError, KeyError):
            detail = response.text
        raise RuntimeError(f"{method} {url} -> {response.status_code} {detail}")
    return response.json() if response.content else None


async def drive(ws_url, token, map_id, start, goal, realtime):
    """Drives one robot session from start to goal; returns True when it arrived."""
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    async with connect(ws_url, additional_headers=headers) as ws:
        x, y, theta, v, w = start[0], start[1], 0.0, 0.0, 0.0
        await ws.send(json.dumps({
            "type": "start",
            "map_id": map_id,
            "pose": {"x": x, "y": y, "theta": theta},
            "goal": {"x": goal[0], "y": goal[1]},
            "robot": {"radius": 0.25, "max_speed": 0.8},
        }))
        started = json.loads(await asyncio.wait_for(ws.recv(), 10))
        if started["type"] != "started":
            raise RuntimeError(f"session refused: {started}")
        print(f"session {started['session_id']} started, path of {len(started['path']['points'])} points")

        arrived = False
        for seq in range(1, MAX_STEPS + 1):
            # The robot moves one period with the last command, then reports.
            x += v * math.cos(theta) * DT_S
            y += v * math.sin(theta) * DT_S
            theta += w * DT_S
            await ws.send(json.dumps({
                "type": "update",
                "seq": seq,
                "pose": {"x": x, "y": y, "theta": theta},
                "velocity": {"v": v, "w": w},
                "dt": DT_S,
                "obstacles": {"points": [], "tracks": []},  # what the sensors see
            }))
            # Exactly one `cmd` per update; `path` may come before it, `arrived` after it.
            while True:
                message = json.loads(await asyncio.wait_for(ws.recv(), 10))
                kind = message["type"]
                if kind == "cmd" and message["seq"] == seq:
                    v, w = message["v"], message["w"]
                    arrived = arrived or message["mode"] == "arrived"
                    if message["mode"] == "failed":
                        raise RuntimeError(f"the controller gave up at ({x:.2f}, {y:.2f})")
                    if seq % 20 == 0:
                        print(f"t {seq * DT_S:5.1f} s  pose ({x:.2f}, {y:.2f})  v {v:.2f}  w {w:.2f}  {message['mode']}")
                    break
                if kind == "path":
                    print(f"new path ({message['reason']}): {len(message['points'])} points")
                elif kind == "arrived":
                    arrived = True
                elif kind == "error":
                    raise RuntimeError(f"session error: {message}")
            if arrived:
                print(f"arrived after {seq * DT_S:.1f} s at ({x:.2f}, {y:.2f})")
                break
            if realtime:
                await asyncio.sleep(DT_S)
        await ws.send(json.dumps({"type": "stop"}))
        return arrived


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", nargs="?", default="http://127.0.0.1:8080")
    parser.add_argument("--realtime", action="store_true", help="wait one control period between updates")
    args = parser.parse_args()
    base = args.base.rstrip("/")
    token = os.environ.get("FUSION_NAV_API_TOKEN") or None
    http = requests.Session()
    if token:
        http.headers["Authorization"] = f"Bearer {token}"

    upload = {"name": "example-room", "format": "grid", "grid": room()}
    described = call(http, "POST", f"{base}/v1/maps", json=upload)
    map_id = described["id"]
    print(f"uploaded map {map_id}: {described['width']} x {described['height']} cells at {described['resolution']} m")
    try:
        start, goal = (1.5, 4.5), (8.5, 4.5)
        plan = call(http, "POST", f"{base}/v1/plan", json={
            "map_id": map_id,
            "start": {"x": start[0], "y": start[1]},
            "goal": {"x": goal[0], "y": goal[1]},
            "planner": "improved",
            "robot_radius": 0.25,
        })
        smoothed = plan["paths"]["smoothed"]
        print(f"plan: {smoothed['length_m']:.2f} m, {len(smoothed['points'])} points, "
              f"{plan['search']['expanded']} nodes expanded in {plan['search']['time_ms']:.2f} ms")
        ws_url = base.replace("http", "ws", 1) + "/v1/sessions/ws"
        arrived = asyncio.run(drive(ws_url, token, map_id, start, goal, args.realtime))
    finally:
        call(http, "DELETE", f"{base}/v1/maps/{map_id}")
        print(f"deleted map {map_id}")
    return 0 if arrived else 1


if __name__ == "__main__":
    sys.exit(main())
