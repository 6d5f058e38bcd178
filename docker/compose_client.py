#!/usr/bin/env python3
"""The client side of docker/test-compose.sh: talks to the service in the container.

    compose_client.py upload BASE MAP.yaml NAME        prints the new map's id
    compose_client.py has-map BASE ID                  exit 0 if listed, 3 if not (404)
    compose_client.py plan BASE ID SX,SY GX,GY         plans; prints the smoothed length
    compose_client.py drive BASE ID SX,SY GX,GY        drives a simulated robot until `arrived`
    compose_client.py hold BASE ID SX,SY GX,GY READY   opens a session, touches READY, waits
                                                       for the server to close; exit 0 on 1001
    compose_client.py unauthorized BASE                exit 0 if /v1/maps answers 401 without a token

Standard library plus `websockets` (>= 13). FUSION_NAV_API_TOKEN, when set, is sent as a
bearer token. The robot is simulated as examples/client.py does: a unicycle integrating
each command over the control period.
"""

import asyncio
import base64
import json
import math
import os
import sys
import urllib.error
import urllib.request
from pathlib import Path

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

DT_S = 0.1
MAX_STEPS = 3000
ROBOT = {"radius": 0.25, "max_speed": 0.8}


def token():
    return os.environ.get("FUSION_NAV_API_TOKEN") or None


def headers(auth=True):
    h = {"Content-Type": "application/json"}
    if auth and token():
        h["Authorization"] = f"Bearer {token()}"
    return h


def call(method, url, body=None, auth=True):
    """One REST call: (status, parsed JSON body or None)."""
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method=method, headers=headers(auth))
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            raw = response.read()
            return response.status, (json.loads(raw) if raw else None)
    except urllib.error.HTTPError as error:
        raw = error.read()
        try:
            return error.code, json.loads(raw)
        except ValueError:
            return error.code, raw.decode(errors="replace")


def point(text):
    x, y = (float(v) for v in text.split(","))
    return x, y


def ws_url(base):
    return base.replace("http", "ws", 1) + "/v1/sessions/ws"


def start_message(map_id, start, goal):
    return {
        "type": "start",
        "map_id": map_id,
        "pose": {"x": start[0], "y": start[1], "theta": 0.0},
        "goal": {"x": goal[0], "y": goal[1]},
        "robot": ROBOT,
    }


def ws_headers():
    return {"Authorization": f"Bearer {token()}"} if token() else {}


def upload(base, yaml_path, name):
    """A ROS map upload: the YAML text and the image file base64-encoded (store.rs)."""
    yaml_path = Path(yaml_path)
    image_name = next(
        line.split(":", 1)[1].strip() for line in yaml_path.read_text().splitlines() if line.startswith("image:")
    )
    image = base64.b64encode((yaml_path.parent / image_name).read_bytes()).decode()
    body = {"name": name, "format": "ros", "yaml": yaml_path.read_text(), "image": image}
    status, map_info = call("POST", f"{base}/v1/maps", body)
    if status != 201:
        sys.exit(f"upload: HTTP {status}: {map_info}")
    print(map_info["id"])
    print(
        f"uploaded {map_info['id']}: {map_info['width']} x {map_info['height']} cells at "
        f"{map_info['resolution']} m",
        file=sys.stderr,
    )
    return 0


def has_map(base, map_id):
    status, body = call("GET", f"{base}/v1/maps/{map_id}")
    if status == 200:
        return 0
    if status == 404:
        return 3
    sys.exit(f"has-map: HTTP {status}: {body}")


def plan(base, map_id, start, goal):
    body = {
        "map_id": map_id,
        "start": {"x": start[0], "y": start[1]},
        "goal": {"x": goal[0], "y": goal[1]},
        "planner": "improved",
        "robot_radius": ROBOT["radius"],
    }
    status, response = call("POST", f"{base}/v1/plan", body)
    if status != 200:
        sys.exit(f"plan: HTTP {status}: {response}")
    smoothed = response["paths"]["smoothed"]
    print(f"plan: {smoothed['length_m']:.3f} m, {len(smoothed['points'])} points")
    return 0


async def drive(base, map_id, start, goal):
    async with connect(ws_url(base), additional_headers=ws_headers()) as ws:
        x, y, theta, v, w = start[0], start[1], 0.0, 0.0, 0.0
        await ws.send(json.dumps(start_message(map_id, start, goal)))
        started = json.loads(await asyncio.wait_for(ws.recv(), 10))
        if started["type"] != "started":
            sys.exit(f"drive: session refused: {started}")
        arrived = False
        for seq in range(1, MAX_STEPS + 1):
            x += v * math.cos(theta) * DT_S
            y += v * math.sin(theta) * DT_S
            theta += w * DT_S
            await ws.send(json.dumps({
                "type": "update",
                "seq": seq,
                "pose": {"x": x, "y": y, "theta": theta},
                "velocity": {"v": v, "w": w},
                "dt": DT_S,
                "obstacles": {"points": [], "tracks": []},
            }))
            while True:
                message = json.loads(await asyncio.wait_for(ws.recv(), 10))
                kind = message["type"]
                if kind == "cmd" and message["seq"] == seq:
                    v, w = message["v"], message["w"]
                    if message["mode"] == "failed":
                        sys.exit(f"drive: the controller gave up at ({x:.2f}, {y:.2f})")
                    arrived = arrived or message["mode"] == "arrived"
                    break
                if kind == "arrived":
                    arrived = True
                elif kind == "error":
                    sys.exit(f"drive: session error: {message}")
            if arrived:
                # `arrived` follows the cmd that reached the goal: read it if it is coming.
                try:
                    message = json.loads(await asyncio.wait_for(ws.recv(), 2))
                    arrived = message["type"] == "arrived" or arrived
                except asyncio.TimeoutError:
                    pass
                distance = math.hypot(goal[0] - x, goal[1] - y)
                print(f"arrived after {seq} updates ({seq * DT_S:.1f} s simulated), {distance:.2f} m from the goal")
                break
        await ws.send(json.dumps({"type": "stop"}))
        try:
            await asyncio.wait_for(ws.wait_closed(), 5)
        except asyncio.TimeoutError:
            pass
        return 0 if arrived else 1


async def hold(base, map_id, start, goal, ready):
    """Opens a session and waits for the server to close it; exit 0 iff the code is 1001."""
    async with connect(ws_url(base), additional_headers=ws_headers(), ping_interval=None) as ws:
        await ws.send(json.dumps(start_message(map_id, start, goal)))
        started = json.loads(await asyncio.wait_for(ws.recv(), 10))
        if started["type"] != "started":
            sys.exit(f"hold: session refused: {started}")
        Path(ready).write_text(started["session_id"] + "\n")
        try:
            async for _ in ws:
                pass
        except ConnectionClosed:
            pass
        code = ws.close_code
        reason = ws.close_reason
    print(f"closed by the server: code {code} ({reason!r})")
    return 0 if code == 1001 else 1


def unauthorized(base):
    status, body = call("GET", f"{base}/v1/maps", auth=False)
    print(f"without a token: HTTP {status}")
    return 0 if status == 401 else 1


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    command, base = argv[1], argv[2].rstrip("/")
    args = argv[3:]
    if command == "upload":
        return upload(base, *args)
    if command == "has-map":
        return has_map(base, *args)
    if command == "plan":
        return plan(base, args[0], point(args[1]), point(args[2]))
    if command == "drive":
        return asyncio.run(drive(base, args[0], point(args[1]), point(args[2])))
    if command == "hold":
        return asyncio.run(hold(base, args[0], point(args[1]), point(args[2]), args[3]))
    if command == "unauthorized":
        return unauthorized(base)
    sys.exit(f"unknown command {command}\n{__doc__}")


if __name__ == "__main__":
    sys.exit(main(sys.argv))
