"""The joint tree of a URDF, from its XML text."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable


def joint_tree(root: ET.Element) -> dict[str, tuple[str, str, str]]:
    """joint name -> (type, parent link, child link)."""
    tree = {}
    for joint in root.iter("joint"):
        parent = joint.find("parent")
        child = joint.find("child")
        if parent is None or child is None:
            continue
        tree[joint.get("name")] = (joint.get("type"), parent.get("link"), child.get("link"))
    return tree


def static_links(tree: dict[str, tuple[str, str, str]], locked_joints: Iterable[str] = ()) -> set[str]:
    """The links of ``tree`` (:func:`joint_tree`) welded to its root link by fixed and locked
    joints only: they never move."""
    locked = set(locked_joints)
    parents = {child: (jname, jtype, parent) for jname, (jtype, parent, child) in tree.items()}
    links = {child for _, _, child in tree.values()} | {parent for _, parent, _ in tree.values()}
    static = set()
    for link in links:
        chain, at = [], link
        while at in parents and (parents[at][1] == "fixed" or parents[at][0] in locked):
            chain.append(at)
            at = parents[at][2]
        if at not in parents:  # the root, reached through welds only
            static.update(chain)
            static.add(at)
    return static
