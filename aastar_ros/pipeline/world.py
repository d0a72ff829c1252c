"""The one world every request sees: the obstacles and the checker built for them, versioned.

Obstacles set by the node's own service, a scene file, MoveIt's collision objects or a planning scene diff all
change this one world. A change builds a new scene and checker and swaps them in as a whole under a lock, so a
plan holds one consistent world from its start to its answer and the next plan sees the change. Every change
raises the version, which the roadmap's validity caches and the planning scene messages carry.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable

from ..robot.checker import CollisionChecker
from ..robot.scene import Scene


@dataclass(frozen=True)
class World:
    """A scene and the checker built for it; swapped as a whole."""

    scene: Scene
    checker: CollisionChecker
    version: int = 0


class WorldModel:
    """Hold the current World; change it through `update` (one change at a time) and tell the listeners."""

    def __init__(self, checker: CollisionChecker):
        self._world = World(checker.scene, checker)
        self._lock = threading.Lock()
        self._listeners: list[Callable[[World], None]] = []

    @property
    def current(self) -> World:
        return self._world

    def add_listener(self, listener: Callable[[World], None]) -> None:
        """Call `listener(world)` after every change (outside the lock; exceptions are the listener's own)."""
        self._listeners.append(listener)

    def update(self, change: Callable[[Scene], Scene]) -> World:
        """Apply `change(scene) -> new scene` and swap in the new world; `change` may raise to refuse.

        Changes are serialised, so two clients editing the scene at once never lose each other's edit.
        """
        with self._lock:
            current = self._world
            scene = change(current.scene)
            if scene is current.scene:
                return current
            self._world = World(scene, current.checker.with_scene(scene), current.version + 1)
            world = self._world
        for listener in self._listeners:
            listener(world)
        return world

    def checker(self) -> tuple[World, CollisionChecker]:
        """Return the current world and a checker of its own for one request (Coal data are per thread)."""
        world = self._world
        return world, world.checker.with_scene(world.scene)
