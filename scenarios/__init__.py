"""Scenes of gouge-warp (installed as gouge_warp.scenarios).

The registry names every scene explicitly: a scene whose module fails to import fails the
registry (an ImportError is an error to see, not a scene to drop silently).
"""

from .brazilian import BrazilianScene
from .oedometer import OedometerScene
from .shear import ShearScene

SCENES = (BrazilianScene, OedometerScene, ShearScene)


def registry() -> dict:
    """Scene name -> scene class."""
    return {cls.name: cls for cls in SCENES}


def scene_class(name: str):
    """The scene class called ``name``; ValueError listing the scenes otherwise."""
    scenes = registry()
    if name not in scenes:
        raise ValueError(f"unknown scene {name!r} (choose from {', '.join(sorted(scenes))})")
    return scenes[name]
