"""Toy traffic: small straight-road Scenarios with known structure, for learnability checks.

A straight road along +x with two to three lanes 3.5 m apart; the ego drives in one of them, and one
to three other vehicles drive along the lanes at their own speeds (some faster than the ego, some
slower, some parked), placed so that they cross the ego's window during the clip. Scenes go through
the same rasterizer as real data (``vgtraj.raster``), so a generator that learns them has learnt the
project's own frames: white background, grey lanes, the black ego at the centre, coloured boxes.

Why a toy set: whether a network *can* learn traffic is a property to measure before a preset gets
GAN time on real data (``vgtraj bench capacity`` / ``vgtraj bench learn``); a set whose structure is
simple and known makes "it learnt lanes, the ego and moving boxes" a checkable statement.
"""

from __future__ import annotations

import numpy as np

from vgtraj.scenario import AgentType, Scenario

LANE_SPACING_M = 3.5
CAR_LENGTH_M, CAR_WIDTH_M = 4.5, 1.9


def toy_scenario(rng: np.random.Generator, index: int, seconds: float, fps: float = 10.0,
                 window_m: tuple[float, float] = (19.2, 10.8)) -> Scenario:
    """One scene; ``window_m`` (along, across) is the clip window the agents are placed to cross."""
    t = int(round(seconds * fps)) + 1
    time = np.arange(t) / fps
    ego_lane = int(rng.integers(0, 2))  # lanes y = 0, 3.5 (and 7.0): the ego drives in lane 0 or 1
    lanes_y = np.arange(3 if rng.random() < 0.5 else 2) * LANE_SPACING_M
    ego_lane = min(ego_lane, len(lanes_y) - 1)
    ego_speed = float(rng.uniform(4.0, 10.0))
    ego_x = ego_speed * time
    half_along = window_m[0] / 2
    xs, ys, vs = [ego_x], [np.full(t, lanes_y[ego_lane])], [ego_speed]
    others = int(rng.integers(1, 4))
    for _ in range(others):
        lane = int(rng.integers(0, len(lanes_y)))
        rel = float(rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 5.0))  # relative speed (m/s) to the ego
        if lane == ego_lane:  # ahead of or behind the ego, drifting away: never drives through it
            side = float(rng.choice([-1.0, 1.0]))
            x0, rel = side * float(rng.uniform(CAR_LENGTH_M + 1.5, half_along - 1.0)), side * abs(rel) / 2
        else:  # crosses the window's middle half-way through the clip
            x0 = float(rng.uniform(-0.4, 0.4)) * half_along - rel * time[-1] / 2
        xs.append(x0 + (ego_speed + rel) * time)
        ys.append(np.full(t, lanes_y[lane]))
        vs.append(ego_speed + rel)
    n = len(xs)
    heading = np.zeros((n, t), np.float32)
    road = [np.array([[-50.0, y], [ego_x[-1] + 50.0, y]], np.float32) for y in lanes_y]
    return Scenario(
        id=f"toy_{index:05d}", source="toy", dt=1.0 / fps,
        agent_ids=np.array(["ego"] + [f"car{k}" for k in range(1, n)]),
        agent_types=np.full(n, AgentType.VEHICLE, np.int8),
        x=np.stack(xs).astype(np.float32), y=np.stack(ys).astype(np.float32), heading=heading,
        length=np.full((n, t), CAR_LENGTH_M, np.float32), width=np.full((n, t), CAR_WIDTH_M, np.float32),
        valid=np.ones((n, t), bool), ego=0, lanes=road, lane_types=["lane"] * len(road),
        meta={"speeds_mps": [round(v, 3) for v in vs]},
    ).validate()


def toy_scenarios(count: int, seconds: float, seed: int = 0, fps: float = 10.0,
                  window_m: tuple[float, float] = (19.2, 10.8)) -> list[Scenario]:
    """``count`` toy scenes of ``seconds`` each, a pure function of ``seed``."""
    rng = np.random.default_rng(seed)
    return [toy_scenario(rng, i, seconds, fps, window_m) for i in range(count)]


def toy_clips(count: int, config, num_frames: int, seed: int = 0) -> list:
    """Toy scenes rendered by the project's rasterizer: ``count`` Clips of ``num_frames`` frames."""
    from vgtraj.raster.render import SceneRenderer

    seconds = num_frames / config.fps
    clips = []
    for i, scene in enumerate(toy_scenarios(count, seconds, seed, config.fps, config.window_m)):
        clips.append(SceneRenderer(scene, config).render(0, num_frames, seed=seed * 100_003 + i))
    return clips
