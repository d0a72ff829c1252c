"""Read the semantic part of an SRDF: planning groups, end effectors and named states (no Pinocchio needed).

Pinocchio reads the disabled collision pairs and the group states as reference configurations; what MoveIt's
interfaces need beyond that (which joints a group holds, its chain's tip, the end effectors) is read here.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Sequence

from .errors import RobotError


@dataclass(frozen=True)
class Group:
    """A planning group as the SRDF writes it: its joints, links, chains (base link, tip link) and subgroups."""

    name: str
    joints: tuple[str, ...] = ()
    links: tuple[str, ...] = ()
    chains: tuple[tuple[str, str], ...] = ()
    subgroups: tuple[str, ...] = ()

    @property
    def tip_link(self) -> str | None:
        """Return the tip link of the group's last chain, or None when the group has no chain."""
        return self.chains[-1][1] if self.chains else None

    @property
    def base_link(self) -> str | None:
        """Return the base link of the group's first chain, or None when the group has no chain."""
        return self.chains[0][0] if self.chains else None


@dataclass(frozen=True)
class EndEffector:
    """An end effector: its name, the group of its own links, the link it is attached to and that link's group."""

    name: str
    group: str
    parent_link: str
    parent_group: str = ""


@dataclass(frozen=True)
class GroupState:
    """A named state of a group: (joint name, value [rad or m]) pairs in the order written."""

    name: str
    group: str
    values: tuple[tuple[str, float], ...]

    def as_dict(self) -> dict[str, float]:
        """Return the state as joint name -> value."""
        return dict(self.values)

    def vector(self, joint_names: Sequence[str]) -> tuple[float, ...]:
        """Return the values in `joint_names` order; raise RobotError naming a joint the state lacks."""
        values = self.as_dict()
        missing = [n for n in joint_names if n not in values]
        if missing:
            raise RobotError(f"group_state {self.name!r} of group {self.group!r} has no value for "
                             f"{', '.join(missing)}")
        return tuple(values[n] for n in joint_names)


@dataclass(frozen=True)
class Semantic:
    """What an SRDF says about a robot beyond its collision pairs."""

    robot: str
    groups: tuple[Group, ...]
    end_effectors: tuple[EndEffector, ...]
    states: tuple[GroupState, ...]

    @property
    def group_names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.groups)

    def group(self, name: str) -> Group:
        """Return the group `name`; raise RobotError naming the groups there are."""
        for g in self.groups:
            if g.name == name:
                return g
        raise RobotError(f"the SRDF has no group {name!r} (groups: {', '.join(self.group_names) or 'none'})")

    def state(self, name: str, group: str | None = None) -> GroupState:
        """Return the named state (of `group`, if given); raise RobotError naming the states there are."""
        for s in self.states:
            if s.name == name and (group is None or s.group == group):
                return s
        of = f" of group {group!r}" if group is not None else ""
        known = ", ".join(f"{s.name} ({s.group})" for s in self.states) or "none"
        raise RobotError(f"the SRDF has no group_state {name!r}{of} (states: {known})")

    def states_of(self, group: str) -> tuple[GroupState, ...]:
        """Return the named states of `group`, in the order written."""
        return tuple(s for s in self.states if s.group == group)


def _attr(element: ET.Element, key: str, source: str) -> str:
    value = element.get(key)
    if value is None or not value.strip():
        name = element.get("name")
        where = f"<{element.tag}{f' name={name!r}' if name else ''}>"
        raise RobotError(f"{source}: {where} lacks the attribute {key!r}")
    return value


def parse_srdf(text: str, source: str = "SRDF") -> Semantic:
    """Parse SRDF text; raise RobotError naming the element at fault (`source` names the text in messages).

    Refused: text that is not XML or whose root is not <robot>, a group, end effector or state without its name
    attributes, a state value that is not a finite number, and an end effector or state naming an unknown group.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotError(f"{source}: not valid XML: {exc}") from None
    if root.tag != "robot":
        raise RobotError(f"{source}: the root element is <{root.tag}>, not <robot>")
    groups = []
    for g in root.findall("group"):
        groups.append(Group(
            name=_attr(g, "name", source),
            joints=tuple(_attr(e, "name", source) for e in g.findall("joint")),
            links=tuple(_attr(e, "name", source) for e in g.findall("link")),
            chains=tuple((_attr(e, "base_link", source), _attr(e, "tip_link", source)) for e in g.findall("chain")),
            subgroups=tuple(_attr(e, "name", source) for e in g.findall("group"))))
    names = [g.name for g in groups]
    doubled = sorted({n for n in names if names.count(n) > 1})
    if doubled:
        raise RobotError(f"{source}: group {doubled[0]!r} is defined twice")
    for g in groups:
        for sub in g.subgroups:
            if sub not in names:
                raise RobotError(f"{source}: group {g.name!r} names the unknown subgroup {sub!r}")

    def known_group(element: ET.Element, key: str, what: str) -> str:
        group = _attr(element, key, source)
        if group not in names:
            raise RobotError(f"{source}: {what} names the unknown group {group!r} "
                             f"(groups: {', '.join(names) or 'none'})")
        return group

    effectors = []
    for e in root.findall("end_effector"):
        name = _attr(e, "name", source)
        parent_group = e.get("parent_group") or ""
        if parent_group:
            known_group(e, "parent_group", f"end_effector {name!r}")
        effectors.append(EndEffector(name, known_group(e, "group", f"end_effector {name!r}"),
                                     _attr(e, "parent_link", source), parent_group))
    states = []
    for s in root.findall("group_state"):
        name = _attr(s, "name", source)
        group = known_group(s, "group", f"group_state {name!r}")
        values = []
        for j in s.findall("joint"):
            joint, raw = _attr(j, "name", source), _attr(j, "value", source)
            try:
                # A multi-dof joint writes several values; the planned joints are 1-dof (see model.check_urdf).
                value = float(raw.split()[0])
            except (ValueError, IndexError):
                value = math.nan
            if not math.isfinite(value):
                raise RobotError(f"{source}: group_state {name!r}: joint {joint!r} value {raw!r} is not a finite "
                                 "number")
            values.append((joint, value))
        states.append(GroupState(name, group, tuple(values)))
    return Semantic(root.get("name") or "", tuple(groups), tuple(effectors), tuple(states))
