"""Plays the autopilot of one cosearch vehicle with pymavlink, a MAVLink
implementation no one on the team wrote, and checks what the vehicle sends.

    python tests/mavlink/autopilot.py WORLD_CONFIG_DIR VEHICLE_COMMAND...

(the vehicle command gets the configuration's path appended)

WORLD_CONFIG_DIR holds a vehicle-0.toml and team.key written by `cosearch
world`; the vehicle flies it as a team of one, its bearing sensor served here
(the line protocol of firmware/src/bearing.rs) and its autopilot played here
over UDP: pymavlink decodes every datagram (a bad CRC is BAD_DATA), the
vehicle's HEARTBEAT must say onboard controller, autopilot invalid, component
191; each SET_POSITION_TARGET_LOCAL_NED must be MAV_FRAME_LOCAL_NED with type
mask 0x0DC0 and addressed to system 1 component 1, at the configured altitude;
while it flies the setpoints must come at 10 Hz or more. The autopilot is
perfect (its state is the last setpoint) and publishes LOCAL_POSITION_NED at
20 Hz and its HEARTBEAT at 1 Hz; while the vehicle listens before its first
step it must hold its start; after a few steps the autopilot stops publishing
positions, and the vehicle must fail safe within its nav_timeout_ms: report
the failsafe, say MAV_STATE_CRITICAL in its heartbeat and stream a hold at
rest where the last position put it. Exit status 0 when every check passed.
"""

import json
import math
import os
import socket
import subprocess
import sys
import time
import tomllib

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

TARGET = (30.0, 30.0)
JOIN_S = 1  # the vehicle listens this long before its first step, holding
FLY_S = 6.0  # seconds of positions before they stop
AFTER_S = 3.0  # seconds watched after that


def fail(why):
    print(f"mavlink check: FAILED: {why}", file=sys.stderr)
    sys.exit(1)


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(v)


def toml_dump(d, prefix=""):
    """A TOML writer for the configuration's plain tables (tomllib only reads)."""
    lines, tables = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {toml_value(v)}")
    for k, v in tables:
        name = f"{prefix}{k}"
        lines.append(f"\n[{name}]")
        lines.append(toml_dump(v, name + "."))
    return "\n".join(lines)


def checksum(body):
    x = 0
    for c in body.encode():
        x ^= c
    return f"{x:02X}"


def main():
    world_dir, vehicle_cmd = sys.argv[1], sys.argv[2:]
    with open(os.path.join(world_dir, "vehicle-0.toml"), "rb") as f:
        config = tomllib.load(f)

    sensor = socket.socket()
    sensor.bind(("127.0.0.1", 0))
    sensor.listen(1)
    mav = mavutil.mavlink_connection(
        "udpin:127.0.0.1:0", dialect="common", source_system=1, source_component=1,
        robust_parsing=True,
    )
    mav_port = mav.port.getsockname()[1]

    start = config["mission"]["starts"][0]
    config["mission"].update(team=1, strategy="single", steps=1000, starts=[start])
    config["radio"] = {"bind": "127.0.0.1:0", "peers": []}
    config["devices"] = {"sensor": f"127.0.0.1:{sensor.getsockname()[1]}"}
    config["autopilot"].update(address=f"127.0.0.1:{mav_port}", bind="127.0.0.1:0")
    config["timing"].update(time_scale=1.0, join_ms=JOIN_S * 1000, collect_timeout_ms=150,
                            plan_timeout_ms=600, nav_timeout_ms=1000, failsafe="hold")
    path = os.path.join(world_dir, "pymavlink-vehicle.toml")
    with open(path, "w") as f:
        f.write(toml_dump(config) + "\n")
    altitude = config["autopilot"]["altitude_m"]
    nav_timeout = config["timing"]["nav_timeout_ms"] / 1000.0

    log = open(os.path.join(world_dir, "pymavlink-vehicle.log"), "w")
    proc = subprocess.Popen(vehicle_cmd + [path], stdout=subprocess.PIPE, stderr=log, text=True)
    os.set_blocking(proc.stdout.fileno(), False)
    sensor.settimeout(10)
    conn, _ = sensor.accept()
    conn.setblocking(False)

    state = {"x": start[0], "y": start[1], "vx": 0.0, "vy": 0.0}  # field frame
    t0 = time.monotonic()
    last_pos = last_hb = 0.0
    stopped_at = None
    setpoints, heartbeats, ids = [], [], set()
    reports, line = [], b""
    try:
        while True:
            now = time.monotonic() - t0
            if now > FLY_S + AFTER_S:
                break
            publishing = now < FLY_S
            if not publishing and stopped_at is None:
                stopped_at = now
            # The autopilot's own messages.
            if now - last_hb >= 1.0:
                last_hb = now
                mav.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                       mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0,
                                       mavutil.mavlink.MAV_STATE_ACTIVE)
            if publishing and now - last_pos >= 0.05:
                last_pos = now
                # Local NED: north is field y, east is field x, down is -altitude.
                mav.mav.local_position_ned_send(int(now * 1000), state["y"], state["x"],
                                                -altitude, state["vy"], state["vx"], 0.0)
            # Everything the vehicle sent, through pymavlink's decoder.
            while True:
                m = mav.recv_match(blocking=False)
                if m is None:
                    break
                t = m.get_type()
                if t == "BAD_DATA":
                    fail(f"pymavlink could not decode a frame: {m}")
                ids.add(m.get_msgId())
                if m.get_srcSystem() != 1 or m.get_srcComponent() != 191:
                    fail(f"sent as {m.get_srcSystem()}/{m.get_srcComponent()}: {m}")
                if t == "HEARTBEAT":
                    if m.type != 18 or m.autopilot != 8:
                        fail(f"heartbeat is not an onboard controller's: {m}")
                    heartbeats.append((now, m.system_status))
                elif t == "SET_POSITION_TARGET_LOCAL_NED":
                    if m.coordinate_frame != mavutil.mavlink.MAV_FRAME_LOCAL_NED:
                        fail(f"frame {m.coordinate_frame}")
                    if m.type_mask != 0x0DC0:
                        fail(f"type mask {m.type_mask:#06x}")
                    if (m.target_system, m.target_component) != (1, 1):
                        fail(f"addressed to {m.target_system}/{m.target_component}")
                    if abs(m.z + altitude) > 1e-6 or m.vz != 0.0:
                        fail(f"not at the configured altitude: {m}")
                    for v in (m.x, m.y, m.vx, m.vy):
                        if not math.isfinite(v):
                            fail(f"non-finite setpoint {m}")
                    # Field x is east (NED y), field y north (NED x).
                    setpoints.append((now, m.y, m.x, m.vy, m.vx))
                    state.update(x=m.y, y=m.x, vx=m.vy, vy=m.vx)
                else:
                    fail(f"unexpected message {t}")
            # The bearing sensor: $BRQ,<seq> answered with the true bearing.
            try:
                chunk = conn.recv(4096)
                if chunk == b"":
                    fail("the vehicle closed its sensor stream")
                line += chunk
            except BlockingIOError:
                pass
            while b"\n" in line:
                raw, line = line.split(b"\n", 1)
                raw = raw.strip().decode()
                if raw.startswith("$BRQ,"):
                    seq = raw[5:].split("*")[0]
                    z = math.atan2(TARGET[1] - state["y"], TARGET[0] - state["x"])
                    body = f"BRG,{seq},{z:.6f}"
                    conn.sendall(f"${body}*{checksum(body)}\r\n".encode())
            try:
                out = proc.stdout.read()
                if out:
                    reports.extend(out.splitlines())
            except (BlockingIOError, TypeError):
                pass
            if proc.poll() is not None:
                fail(f"the vehicle exited early with {proc.returncode}")
            time.sleep(0.002)
    finally:
        conn.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    try:
        rest = proc.stdout.read()
        if rest:
            reports.extend(rest.splitlines())
    except (BlockingIOError, TypeError):
        pass
    events = [json.loads(r) for r in reports if r.strip()]

    if ids - {0, 84}:
        fail(f"message ids {sorted(ids)}")
    # While it listens before its first step the vehicle holds its start.
    listening = [s for s in setpoints if 0.3 < s[0] < JOIN_S - 0.1]
    if len(listening) < 10 or any(s[1:] != (start[0], start[1], 0.0, 0.0) for s in listening):
        fail(f"no hold at the start while listening: {listening[:3]}")
    flying = [s for s in setpoints if s[0] < stopped_at]
    steps = [e for e in events if e.get("event") == "step"]
    if len(steps) < 3:
        fail(f"only {len(steps)} steps flown before the positions stopped")
    # Setpoint rate while flying: after the first step began.
    times = [s[0] for s in flying if s[0] > JOIN_S + 1.0]
    span = times[-1] - times[0] if len(times) > 1 else 0.0
    rate = (len(times) - 1) / span if span > 0 else 0.0
    gaps = [b - a for a, b in zip(times, times[1:])]
    if rate < 10.0 or max(gaps) > 0.5:
        fail(f"setpoints at {rate:.1f} Hz, largest gap {max(gaps):.3f} s")
    failsafes = [e for e in events if e.get("event") == "failsafe"]
    if len(failsafes) != 1 or failsafes[0].get("reason") != "no navigation solution":
        fail(f"no navigation failsafe reported: {failsafes}")
    critical = [t for t, status in heartbeats if status == 5]
    if not critical or critical[0] - stopped_at > nav_timeout + 1.5:
        fail(f"heartbeat never said MAV_STATE_CRITICAL in time: {heartbeats}")
    if any(status == 5 for t, status in heartbeats if t < stopped_at):
        fail("critical before the positions stopped")
    holds = [s for s in setpoints if s[0] > critical[0]]
    if len(holds) < 10:
        fail(f"{len(holds)} hold setpoints after the failsafe")
    x, y = holds[0][1], holds[0][2]
    for _, hx, hy, vx, vy in holds:
        if (hx, hy, vx, vy) != (x, y, 0.0, 0.0):
            fail(f"the hold moves: {(hx, hy, vx, vy)} after {(x, y)}")
    print(
        f"mavlink check: {len(setpoints)} setpoints and {len(heartbeats)} heartbeats decoded by "
        f"pymavlink, ids {sorted(ids)}; {len(steps)} steps flown at {rate:.1f} Hz (largest gap "
        f"{max(gaps) * 1000:.0f} ms); failsafe {critical[0] - stopped_at:.2f} s after the last "
        f"position, holding at ({x:.2f}, {y:.2f})"
    )


if __name__ == "__main__":
    main()
