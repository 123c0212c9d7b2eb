"""Built-in procedural scenes by name, and :func:`load_scene` for names and files alike.

Each built-in lives in ``pyclrender.scenes.<module>`` as ``build(width, height, **params)``;
modules are imported only when their scene is asked for.
"""
from __future__ import annotations

import importlib
import inspect
from pathlib import Path

from .errors import SceneError
from .format import load_toml_scene
from .mitsuba import load_mitsuba_scene
from .model import Scene

_BUILTIN = {"cornell-glossy": "cornell_glossy", "chess": "chess", "gloss-ladder": "gloss_ladder",
            "cornell-animated": "cornell_animated", "turntable": "turntable"}
_CAMERA_OVERRIDES = ("width", "height")


def list_builtin_scenes() -> list:
    """Names accepted by :func:`load_scene` besides file paths."""
    return sorted(_BUILTIN)


def describe_builtin_scene(name: str) -> str:
    """The first line of the built-in scene's docstring, without its leading ``name``."""
    if name not in _BUILTIN:
        raise SceneError(f"unknown built-in scene {name!r} (one of {list_builtin_scenes()})")
    doc = importlib.import_module(f"pyclrender.scenes.{_BUILTIN[name]}").__doc__ or ""
    first = doc.strip().splitlines()[0] if doc.strip() else ""
    prefix = f"``{name}``:"
    return first[len(prefix):].strip() if first.startswith(prefix) else first


def builtin_scene(name: str, **params) -> Scene:
    """Build the built-in scene ``name``; ``params`` go to its ``build`` function."""
    if name not in _BUILTIN:
        raise SceneError(f"unknown built-in scene {name!r} (one of {list_builtin_scenes()})")
    build = importlib.import_module(f"pyclrender.scenes.{_BUILTIN[name]}").build
    accepted = set(inspect.signature(build).parameters)
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise SceneError(f"built-in scene {name!r}: unknown parameter {unknown[0]!r} "
                         f"(accepted: {sorted(accepted)})")
    return build(**params)


def load_scene(name_or_path, **overrides) -> Scene:
    """A Scene from a built-in name, a ``.toml`` scene file or a Mitsuba 3 ``.xml`` file.

    Parameters
    ----------
    name_or_path : str or path
        One of :func:`list_builtin_scenes`, or a file path.
    **overrides
        ``width`` and ``height`` set the camera's resolution for any scene. Other keys are the
        built-in's parameters, or ``$name`` parameters of a Mitsuba file (overriding its
        ``<default>``s); the TOML format takes no others.

    Raises
    ------
    SceneError
        Naming the file, field and value of whatever is wrong.
    """
    key = str(name_or_path)
    if key in _BUILTIN:
        return builtin_scene(key, **overrides)
    path = Path(name_or_path)
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".xml"):
        if not path.exists():
            raise SceneError(f"{key}: not a built-in scene ({', '.join(list_builtin_scenes())}) "
                             f"nor an existing .toml or .xml file")
        raise SceneError(f"{key}: unknown scene file type {suffix!r} (.toml or .xml)")
    # Strings are a Mitsuba file's own $width / $height parameters (``-D height=48``), not ours.
    camera = {k: overrides[k] for k in _CAMERA_OVERRIDES
              if k in overrides and not isinstance(overrides[k], str)}
    if suffix == ".xml":
        scene = load_mitsuba_scene(path, **overrides)
    else:
        extra = sorted(set(overrides) - set(_CAMERA_OVERRIDES))
        if extra:
            raise SceneError(f"{key}: unknown override {extra[0]!r} for a TOML scene "
                             f"(only {_CAMERA_OVERRIDES})")
        scene = load_toml_scene(path)
    if camera:
        scene = scene.with_resolution(camera.get("width", scene.camera.width),
                                      camera.get("height", scene.camera.height))
    return scene
