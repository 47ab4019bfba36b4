"""Scenes of gouge-warp (installed as gouge_warp.scenarios)."""


def registry() -> dict:
    """Scene name -> scene class."""
    from .brazilian import BrazilianScene

    scenes = {BrazilianScene.name: BrazilianScene}
    try:
        from .oedometer import OedometerScene
        from .shear import ShearScene

        scenes[OedometerScene.name] = OedometerScene
        scenes[ShearScene.name] = ShearScene
    except ImportError:
        pass
    return scenes
