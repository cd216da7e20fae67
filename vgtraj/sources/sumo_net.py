"""SUMO inputs for one simulated network: the road network, the demand, and the static map.

netgenerate builds the network (grid, spider, random or perturbed grid, signals guessed at real
junctions), randomTrips.py builds seeded demand over a vTypeDistribution whose many vTypes give varied
box sizes, and sumolib reads back the lane centre lines (junction-internal lanes included, resampled
because SUMO shapes are sparse) and the stop point of every signalled incoming lane.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vgtraj.errors import VgtrajError

NET_KINDS = ("grid", "spider", "random", "perturbed_grid")


def sumo_home() -> Path:
    """The wheel's SUMO tree (with tools/). Read from the `sumo` package: libsumo resets $SUMO_HOME."""
    import sumo

    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str) -> str:
    return str(sumo_home() / "bin" / name)


def run_tool(cmd: list[str], what: str) -> None:
    env = {"SUMO_HOME": str(sumo_home()), "PATH": str(sumo_home() / "bin")}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise VgtrajError(f"{what} failed (exit {proc.returncode}): {' | '.join(tail)}")


def _uniform(rng: np.random.Generator, bounds) -> float:
    lo, hi = bounds
    return float(rng.uniform(lo, hi))


def _integer(rng: np.random.Generator, bounds) -> int:
    lo, hi = bounds
    return int(rng.integers(lo, hi + 1))


def build_network(kind: str, rng: np.random.Generator, cfg, out: Path, seed: int) -> tuple[Path, dict]:
    """Run netgenerate for one network of ``kind``; returns the .net.xml and the drawn parameters."""
    net = cfg.net
    if kind == "grid":
        params = {"grid.number": _integer(rng, net["grid_number"]), "grid.length": _uniform(rng, net["grid_length"])}
        args = ["--grid"]
    elif kind == "spider":
        params = {
            "spider.arm-number": _integer(rng, net["spider_arms"]),
            "spider.circle-number": _integer(rng, net["spider_circles"]),
            "spider.space-radius": _uniform(rng, net["spider_radius"]),
        }
        args = ["--spider", "--spider.omit-center"] if params["spider.arm-number"] > 4 else ["--spider"]
    elif kind in ("random", "perturbed_grid"):
        params = {
            "rand.iterations": _integer(rng, net["rand_iterations"]),
            "rand.min-distance": _uniform(rng, net["rand_min_distance"]),
            "rand.max-distance": _uniform(rng, net["rand_max_distance"]),
            "rand.bidi-probability": 1.0,
        }
        args = ["--rand"]
        if kind == "perturbed_grid":
            sd = _uniform(rng, net["perturb"])
            args += ["--rand.grid", "--perturb-x", f"norm(0,{sd:.2f})", "--perturb-y", f"norm(0,{sd:.2f})"]
            params["perturb"] = sd
    else:
        raise VgtrajError(f"unknown network kind {kind!r}; choose from {', '.join(NET_KINDS)}")
    for key, value in list(params.items()):
        if key != "perturb":
            args += [f"--{key}", f"{value:.2f}" if isinstance(value, float) else str(value)]
    path = out / "net.net.xml"
    cmd = [sumo_binary("netgenerate"), *args, "-L", str(net["max_lanes"]), "--random-lanenumber",
           "-S", str(net["speed"]), "--no-turnarounds", "--tls.guess",
           "--tls.guess.threshold", str(net["tls_threshold"]), "--tls.default-type", net["tls_type"],
           "--seed", str(seed), "--xml-validation", "never", "-o", str(path)]
    run_tool(cmd, f"netgenerate ({kind})")
    return path, params


def _vtype_lines(rng: np.random.Generator, mix: dict, count: int) -> list[str]:
    """``count`` vTypes sampled from the class mix; each has its own (truncated normal) box size."""
    classes = list(mix)
    probs = np.array([mix[c]["share"] for c in classes], float)
    probs /= probs.sum()
    lines = []
    for i in range(count):
        cls = classes[int(rng.choice(len(classes), p=probs))]
        spec = mix[cls]

        def draw(key, spec=spec):
            mean, sd, lo, hi = spec[key]
            return float(np.clip(rng.normal(mean, sd), lo, hi))

        attrs = {
            "id": f"t{i:02d}_{cls}", "vClass": spec.get("vclass", cls),
            "length": f"{draw('length'):.2f}", "width": f"{draw('width'):.2f}",
            "height": f"{draw('height'):.2f}", "probability": "1",
        }
        if "speed_factor" in spec:
            attrs["speedFactor"] = spec["speed_factor"]
        if "gui_shape" in spec:
            attrs["guiShape"] = spec["gui_shape"]
        lines.append("  <vType " + " ".join(f'{k}="{v}"' for k, v in attrs.items()) + "/>")
    return lines


def build_demand(net_path: Path, rng: np.random.Generator, cfg, out: Path, seed: int, end: float) -> tuple[Path, dict]:
    """randomTrips.py over the vType mix, validated (routable) by duarouter. Returns routes and params."""
    dem = cfg.demand
    vtypes = out / "vtypes.add.xml"
    body = _vtype_lines(rng, dem["mix"], int(dem["num_vtypes"]))
    vtypes.write_text('<additional>\n <vTypeDistribution id="mix">\n' + "\n".join(body)
                      + "\n </vTypeDistribution>\n</additional>\n")
    period = _uniform(rng, dem["period"])
    routes = out / "routes.rou.xml"
    cmd = [sys.executable, str(sumo_home() / "tools" / "randomTrips.py"), "-n", str(net_path),
           "-r", str(routes), "-o", str(out / "trips.xml"), "--fringe-factor", str(dem["fringe_factor"]),
           "--period", f"{period:.3f}", "--min-distance", str(dem["min_trip_distance"]), "--validate",
           "--seed", str(seed), "-b", "0", "-e", f"{end:.1f}", "--trip-attributes", 'type="mix"',
           "--additional-files", str(vtypes)]
    run_tool(cmd, "randomTrips.py")
    return routes, {"period": period}


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline (end points kept)."""
    points = np.asarray(points, np.float64)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return points[:1]
    n = max(int(np.ceil(s[-1] / spacing)), 1) + 1
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


@dataclass
class Light:
    """One signal head per incoming lane: its stop point and the link whose state it shows."""

    id: str
    tls: str
    lane: str
    stop_point: tuple[float, float]
    link_index: int
    arrow: bool  # the lane only turns (no straight link): ScenarioNet's ARROW_* states


@dataclass
class StaticMap:
    lanes: dict[str, tuple[str, np.ndarray, float, float]]  # id -> (type, [K,2] points, width, speed)
    lights: list[Light]


def read_map(net_path: Path, spacing: float) -> StaticMap:
    """Lane centre lines (internal lanes too) and one Light per signalled incoming lane."""
    import sumolib

    net = sumolib.net.readNet(str(net_path), withInternal=True)
    lanes = {}
    lights = []
    for edge in net.getEdges():
        for lane in edge.getLanes():
            allowed = lane.getPermissions()
            kind = "LANE_BIKE_LANE" if allowed and set(allowed) <= {"bicycle"} else "LANE_SURFACE_STREET"
            pts = resample(np.asarray(lane.getShape(), float)[:, :2], spacing)
            lanes[lane.getID()] = (kind, pts, float(lane.getWidth()), float(lane.getSpeed()))
            conns = [c for c in lane.getOutgoing() if c.getTLSID()]
            if not conns:
                continue
            straight = [c for c in conns if c.getDirection() == "s"]
            main = min(straight or conns, key=lambda c: c.getTLLinkIndex())
            end = lane.getShape()[-1]
            lights.append(Light(id=f"tl_{lane.getID()}", tls=main.getTLSID(), lane=lane.getID(),
                                stop_point=(float(end[0]), float(end[1])), link_index=int(main.getTLLinkIndex()),
                                arrow=not straight))
    return StaticMap(lanes=lanes, lights=lights)
