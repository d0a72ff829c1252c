"""The one world every request sees: the obstacles and the checker built for them, versioned.

Obstacles set by the node's own service, a scene file, MoveIt's collision objects or a planning scene diff all
change this one world. A change builds a new scene and checker and swaps them in as a whole under a lock, so a
plan holds one consistent world from its start to its answer and the next plan sees the change. Every change
raises the version, which the roadmap's validity caches and the planning scene messages carry. The scene holds the
bodies attached to robot links too (carried parts: ~/attach_object, MoveIt's AttachedCollisionObject), so attaching
or detaching is a change like any other: a new checker, a new version, and validity cached per scene key.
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
        self._local = threading.local()     # per thread: (world, its checker copy)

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
        """Return the current world and a checker of its own for one request (Coal data are per thread).

        The copy is kept per thread and world (a request runs on one thread from its start to its answer): the
        next request on that thread in the same world reuses it, its counters reset, instead of copying again
        (about 0.5 ms a request)."""
        world = self._world
        local = self._local
        cached = getattr(local, "entry", None)
        if cached is not None and cached[0] is world:
            checker = cached[1]
            checker.reset_counters()
            return world, checker
        checker = world.checker.with_scene(world.scene)
        local.entry = (world, checker)
        return world, checker
