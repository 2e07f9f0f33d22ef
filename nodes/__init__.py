"""cuegraph's node types. ``register_all`` registers every artifact type and node type."""

from __future__ import annotations

import importlib

NODE_MODULES = [
    "nodes.io",
    "nodes.synth",
    "nodes.poseio",
    "nodes.snake",
    "nodes.track",
    "nodes.outline_motion",
    "nodes.hinge",
    "nodes.pivots",
    "nodes.doll",
    "nodes.signal",
    "nodes.anticipation",
    "nodes.cartoon",
    "nodes.caricature",
    "nodes.gait",
    "nodes.plot",
    "nodes.plot_tracks",
    "nodes.background",
    "nodes.render",
    "nodes.augment",
    "nodes.deform",
    "nodes.futurist",
]

_registered = False


def register_all() -> None:
    """Import the node modules; their ``@node`` decorators fill engine.registry.REGISTRY."""
    global _registered
    if _registered:
        return
    from nodes.types import register_types

    register_types()
    for name in NODE_MODULES:
        importlib.import_module(name)
    _registered = True
