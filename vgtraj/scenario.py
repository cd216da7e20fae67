"""The Scenario contract: the one thing every scenario source produces and the rasterizer consumes.

Plain numpy arrays in the world frame, SI units (see ``shared/design/pipeline.md``). Sources build a
``Scenario`` and call :meth:`Scenario.validate` once, at the boundary, so a bad record fails with a
named error (file, record, scenario id, field) instead of a crash three stages later.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from vgtraj.errors import InputError


class AgentType(IntEnum):
    VEHICLE = 0
    PEDESTRIAN = 1
    CYCLIST = 2
    OTHER = 3


class LightState(IntEnum):
    UNKNOWN = 0
    RED = 1
    YELLOW = 2
    GREEN = 3


class ScenarioError(InputError):
    """A scenario that breaks the contract: names the file, record, scenario id and field."""

    def __init__(self, path, problem: str, record=None, scenario_id: str | None = None, field: str | None = None):
        self.scenario_id = scenario_id
        self.field = field
        parts = []
        if scenario_id:
            parts.append(f"scenario {scenario_id}")
        if field:
            parts.append(f"field {field}")
        prefix = ", ".join(parts)
        super().__init__(path, f"{prefix}: {problem}" if prefix else problem, record=record)


@dataclass
class Scenario:
    """One recorded or simulated episode. Arrays are [N agents, T frames] unless noted."""

    id: str
    source: str  # "womd", "scenarionet:<dataset>", "sumo"
    dt: float  # seconds between frames
    agent_ids: np.ndarray  # [N] str
    agent_types: np.ndarray  # [N] int8, AgentType
    x: np.ndarray  # [N,T] float32, box centre (m)
    y: np.ndarray
    heading: np.ndarray  # [N,T] float32, rad, counter-clockwise from +x
    length: np.ndarray  # [N,T] float32 (m)
    width: np.ndarray
    valid: np.ndarray  # [N,T] bool
    ego: int  # index into agents
    lanes: list[np.ndarray] = field(default_factory=list)  # each [K,2] float32 centre line (m)
    lane_types: list[str] = field(default_factory=list)
    lights_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))  # [L,2] stop points
    lights_state: np.ndarray | None = None  # [L,T] int8, LightState
    lights_raw: np.ndarray | None = None  # [L,T] int16, the source's own state code (optional)
    meta: dict = field(default_factory=dict)  # free-form provenance: file, dataset, raw ids

    @property
    def num_frames(self) -> int:
        return int(self.x.shape[1]) if self.x.ndim == 2 else 0

    @property
    def num_agents(self) -> int:
        return len(self.agent_ids)

    @property
    def num_lights(self) -> int:
        return int(self.lights_pos.shape[0])

    @property
    def ego_id(self) -> str:
        return str(self.agent_ids[self.ego])

    @property
    def duration(self) -> float:
        return self.num_frames * self.dt

    def validate(self, path="<memory>", record=None) -> Scenario:
        """Check the contract and normalise dtypes in place; raise ScenarioError naming the field.

        Values of invalid states carry no meaning; they are set to 0 so NaNs never travel on.
        """

        def fail(fld, problem):
            raise ScenarioError(path, problem, record=record, scenario_id=self.id or None, field=fld)

        if not isinstance(self.dt, (int, float, np.floating)) or not np.isfinite(self.dt) or self.dt <= 0:
            fail("dt", f"must be a positive number of seconds, got {self.dt!r}")
        self.dt = float(self.dt)
        self.agent_ids = np.asarray([str(a) for a in self.agent_ids], dtype=str)
        n = len(self.agent_ids)
        if n == 0:
            fail("agent_ids", "scenario has no agents")
        if len(set(self.agent_ids.tolist())) != n:
            fail("agent_ids", "agent ids are not unique")
        self.agent_types = np.asarray(self.agent_types, dtype=np.int8)
        if self.agent_types.shape != (n,):
            fail("agent_types", f"shape {self.agent_types.shape} does not match {n} agents")
        if self.agent_types.size and (self.agent_types.min() < 0 or self.agent_types.max() > 3):
            fail("agent_types", "values must be AgentType codes 0..3")
        self.valid = np.asarray(self.valid, dtype=bool)
        if self.valid.ndim != 2 or self.valid.shape[0] != n:
            fail("valid", f"shape {self.valid.shape} is not [{n}, T]")
        t = self.valid.shape[1]
        if t == 0:
            fail("valid", "scenario has no frames")
        for name in ("x", "y", "heading", "length", "width"):
            arr = np.asarray(getattr(self, name), dtype=np.float32)
            if arr.shape != (n, t):
                fail(name, f"shape {arr.shape} does not match [{n}, {t}] (length mismatch)")
            bad = self.valid & ~np.isfinite(arr)
            if bad.any():
                i, k = np.argwhere(bad)[0]
                fail(name, f"non-finite value (NaN/inf) for agent {self.agent_ids[i]} at frame {k}")
            arr = np.where(self.valid, arr, np.float32(0)).astype(np.float32)
            setattr(self, name, arr)
        for name in ("length", "width"):
            arr = getattr(self, name)
            bad = self.valid & (arr <= 0)
            if bad.any():
                i, k = np.argwhere(bad)[0]
                fail(name, f"non-positive box size {arr[i, k]} for agent {self.agent_ids[i]} at frame {k}")
        if self.ego is None or not (0 <= int(self.ego) < n):
            fail("ego", f"ego index {self.ego!r} is missing or outside 0..{n - 1}")
        self.ego = int(self.ego)
        if not self.valid[self.ego].any():
            fail("ego", f"ego {self.agent_ids[self.ego]} is never valid")
        self.lanes = [np.asarray(p, dtype=np.float32).reshape(-1, 2) for p in self.lanes]
        if not self.lane_types:
            self.lane_types = ["lane"] * len(self.lanes)
        if len(self.lane_types) != len(self.lanes):
            fail("lane_types", f"{len(self.lane_types)} types for {len(self.lanes)} lanes")
        # one check over all points (thousands of lanes per WOMD scene); find the bad lane only on failure
        if self.lanes and not np.isfinite(np.concatenate(self.lanes)).all():
            j = next(j for j, p in enumerate(self.lanes) if not np.isfinite(p).all())
            fail("lanes", f"lane {j} has non-finite points")
        self.lights_pos = np.asarray(self.lights_pos, dtype=np.float32).reshape(-1, 2)
        n_l = self.lights_pos.shape[0]
        if not np.isfinite(self.lights_pos).all():
            fail("lights_pos", "non-finite stop point")
        if self.lights_state is None:
            self.lights_state = np.zeros((n_l, t), np.int8)
        self.lights_state = np.asarray(self.lights_state, dtype=np.int8)
        if self.lights_state.shape != (n_l, t):
            fail("lights_state", f"shape {self.lights_state.shape} does not match [{n_l}, {t}]")
        if self.lights_state.size and (self.lights_state.min() < 0 or self.lights_state.max() > 3):
            fail("lights_state", "values must be LightState codes 0..3")
        if self.lights_raw is not None:
            self.lights_raw = np.asarray(self.lights_raw, dtype=np.int16)
            if self.lights_raw.shape != (n_l, t):
                fail("lights_raw", f"shape {self.lights_raw.shape} does not match [{n_l}, {t}]")
        return self

    def summary(self) -> dict:
        """The `vgtraj inspect --json` record (exactly these keys)."""
        return {
            "id": self.id,
            "source": self.source,
            "num_frames": self.num_frames,
            "dt": self.dt,
            "num_agents": self.num_agents,
            "num_lanes": len(self.lanes),
            "num_traffic_lights": self.num_lights,
            "ego_id": self.ego_id,
        }
