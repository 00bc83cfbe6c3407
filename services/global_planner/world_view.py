"""The static world as the global planner's strategies see it: rasters on demand, setups cached.

`PlannerWorld` holds one world (a scenario's or a map file's `World` and its
grid occupancy, loaded by common.scenario like the threat service does) and,
optionally, a route graph. A strategy asks for the raster at the resolution it
needs (`raster(resolution_m)`, common.world.rasterize, built once per
resolution) and precomputes what it wants once per world and vehicle through
its `setup` hook (`context(...)`, cached here, so the cache lives exactly as
long as the world).
"""

from __future__ import annotations

import threading
from typing import Any

from common.config import ConfigError
from common.lane_graph import RouteGraph, load_graph
from common.scenario import Scenario, World, load_grid, load_world
from common.world import StaticMap, rasterize


class PlannerWorld:
    """One static world: rasters by resolution and strategy setups by (strategy, vehicle, params)."""

    def __init__(self, world: World, grid_occupied=None, graph: RouteGraph | None = None) -> None:
        self.world = world
        self.grid_occupied = grid_occupied
        self.graph = graph
        self._rasters: dict[float, StaticMap] = {}
        self._contexts: dict[tuple, Any] = {}
        self._lock = threading.Lock()  # a fleet's planners may share one world

    def raster(self, resolution_m: float) -> StaticMap:
        key = round(float(resolution_m), 6)
        with self._lock:
            if key not in self._rasters:
                self._rasters[key] = rasterize(self.world, key, self.grid_occupied)
            return self._rasters[key]

    def context(self, strategy_name: str, setup, vehicle, params) -> Any:
        """`setup(self, vehicle, params)`, once per (strategy, vehicle, params) for this world."""
        key = (strategy_name, vehicle, params)
        with self._lock:
            if key in self._contexts:
                return self._contexts[key]
        made = setup(self, vehicle, params)  # outside the lock: it may ask for rasters
        with self._lock:
            return self._contexts.setdefault(key, made)


def planner_world(scenario: Scenario | None, map_file: str = "", graph_file: str = "") -> PlannerWorld | None:
    """The planner's world: the map file's if given, else the scenario's (None without either)."""
    if map_file:
        world, grid = load_world(map_file)
    elif scenario is not None:
        world, grid = scenario.world, load_grid(scenario)
    else:
        world, grid = None, None
    graph = world.graph if world is not None else None  # the scenario's or map's own lanes
    if graph_file:  # a graph file replaces them
        try:
            graph = load_graph(graph_file)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"graph {graph_file!r}: {exc}") from None
    if world is None:
        if graph is not None:
            raise ConfigError("graph given without a world: give map = 'FILE.toml' or --scenario")
        return None
    return PlannerWorld(world, grid, graph)
