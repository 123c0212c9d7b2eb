"""The project's own scene format: TOML (read with the standard library's ``tomllib``).

The schema, with an example, is in ``docs/scene-format.md``. Unknown keys are errors, so a typo
cannot silently fall back to a default. :func:`save_scene` writes geometry inline (type
``triangles``), so a saved scene is one self-contained file that loads back to the same arrays.
"""
from __future__ import annotations

import dataclasses
import json
import os
import tomllib
from pathlib import Path
from typing import Optional

import numpy as np

from . import shapes, transforms
from .builder import SceneBuilder
from .camera import Camera
from .emitters import IDENTITY16, Emitter, environment_light, point_light
from .errors import SceneError
from .materials import Material, ggx, lambert, phong, ward
from .meshes import load_mesh_file
from .model import Scene

_MATERIAL_KEYS = {"lambert": {"albedo"}, "phong": {"specular", "exponent", "diffuse"},
                  "ward": {"specular", "alpha", "diffuse"},
                  "ggx": {"specular", "alpha", "fresnel", "diffuse"}}
_SHAPE_KEYS = {"mesh": {"file", "face_normals"}, "rectangle": set(), "cube": set(),
               "sphere": {"center", "radius", "subdivisions"},
               "triangles": {"vertices", "triangles", "normals"}}
_MESH_ALIASES = ("obj", "ply", "stl", "glb", "gltf")  # type = "ply" reads like Mitsuba's
_SHAPE_KEYS.update({a: _SHAPE_KEYS["mesh"] for a in _MESH_ALIASES})
_EMITTER_KEYS = {"point": {"position", "intensity"},
                 "spot": {"position", "target", "direction", "intensity", "cutoff_angle",
                          "beam_width"},
                 "environment": {"radiance", "file", "scale", "transform"}}
_CAMERA_KEYS = {"eye", "target", "up", "fov", "width", "height"}
_ANIMATED_KEYS = {"keyframes", "pivot"}          # on a shape or the camera
_ANIMATION_KEYS = {"start", "end", "fps"}


def _check_keys(table: dict, allowed: set, where: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise SceneError(f"{where}: unknown key {extra[0]!r} (allowed: {sorted(allowed)})")


def _typed(table: dict, kinds: dict, where: str) -> str:
    kind = table.get("type")
    if kind not in kinds:
        raise SceneError(f"{where}: type: unknown type {kind!r} (one of {sorted(kinds)})")
    return kind


def parse_transform(steps, where: str) -> np.ndarray:
    """A list of one-key tables (translate/rotate/scale/matrix/look_at) as one 4x4 matrix."""
    if not isinstance(steps, list):
        raise SceneError(f"{where}: transform must be a list of steps, got {steps!r}")
    mats = []
    for i, step in enumerate(steps):
        at = f"{where}: transform[{i}]"
        if not isinstance(step, dict) or len(step) != 1:
            raise SceneError(f"{at}: each step is one of {{translate=..}}, {{rotate=[x,y,z,deg]}}"
                             f", {{scale=..}}, {{matrix=[16]}}, {{look_at=..}}; got {step!r}")
        (op, value), = step.items()
        try:
            if op == "translate":
                mats.append(transforms.translate(value))
            elif op == "rotate":
                if not isinstance(value, list) or len(value) != 4:
                    raise ValueError(f"rotate is [axis_x, axis_y, axis_z, degrees], got {value!r}")
                mats.append(transforms.rotate(value[:3], value[3]))
            elif op == "scale":
                mats.append(transforms.scale(value))
            elif op == "matrix":
                mats.append(transforms.matrix(np.asarray(value, dtype=np.float64).reshape(-1)))
            elif op == "look_at":
                _check_keys(value, {"origin", "target", "up"}, at)
                mats.append(transforms.look_at(value["origin"], value["target"],
                                               value.get("up", [0, 1, 0])))
            else:
                raise SceneError(f"{at}: unknown transform {op!r} "
                                 f"(translate, rotate, scale, matrix, look_at)")
        except (ValueError, TypeError, KeyError) as exc:
            if isinstance(exc, SceneError):
                raise
            raise SceneError(f"{at}: {op}: {exc}") from exc
    return transforms.compose(*mats)


def _material(t: dict, where: str) -> Material:
    kind = _typed(t, _MATERIAL_KEYS, where)
    name = t.get("name")
    _check_keys(t, _MATERIAL_KEYS[kind] | {"name", "type"}, where)
    try:
        if kind == "lambert":
            return lambert(name, t["albedo"])
        kd = t.get("diffuse", 0.0)
        if kind == "phong":
            return phong(name, t["specular"], t["exponent"], kd=kd)
        if kind == "ward":
            return ward(name, t["specular"], t["alpha"], kd=kd)
        return ggx(name, t["specular"], t["alpha"], fresnel=t.get("fresnel", "none"), kd=kd)
    except KeyError as exc:
        raise SceneError(f"{where} {name!r}: missing key {exc.args[0]!r}") from None
    except SceneError as exc:
        raise SceneError(f"{where}: {exc}") from None


def _resolve(base: Path, name, where: str) -> Path:
    if not isinstance(name, str) or not name:
        raise SceneError(f"{where}: file must be a path string, got {name!r}")
    p = Path(name)
    return p if p.is_absolute() else Path(os.path.normpath(base / p))


def _shape(b: SceneBuilder, t: dict, i: int, base: Path, where: str) -> None:
    kind = _typed(t, _SHAPE_KEYS, where)
    _check_keys(t, _SHAPE_KEYS[kind] | {"name", "type", "material", "emission", "transform"}
                | _ANIMATED_KEYS, where)
    if "material" not in t:
        raise SceneError(f"{where}: material: every shape names a material")
    m = parse_transform(t["transform"], where) if "transform" in t else None
    name, source = t.get("name", f"{kind}{i}"), where
    if kind == "mesh" or kind in _MESH_ALIASES:
        path = _resolve(base, t.get("file"), where)
        if kind != "mesh" and path.suffix.lower() != "." + kind:
            raise SceneError(f"{where}: file: type {kind!r} but the file is {path.name!r}")
        v, f, n = load_mesh_file(path, face_normals=bool(t.get("face_normals", False)))
        source, name = str(path), t.get("name", path.stem)
    elif kind == "triangles":
        try:
            v = np.asarray(t["vertices"], dtype=np.float64)
            f = np.asarray(t["triangles"], dtype=np.int64)
            n = np.asarray(t["normals"], dtype=np.float64) if "normals" in t else None
        except (KeyError, ValueError) as exc:
            raise SceneError(f"{where}: triangles shape needs vertices and triangles arrays "
                             f"({exc})") from None
    elif kind == "sphere":
        try:
            v, f, n = shapes.sphere(t.get("center", [0, 0, 0]), float(t.get("radius", 1.0)),
                                    int(t.get("subdivisions", 3)))
        except ValueError as exc:
            raise SceneError(f"{where}: {exc}") from None
    else:
        v, f, n = getattr(shapes, kind)()
    b.add_mesh(name, v, f, t["material"], transform=m, normals=n, emission=t.get("emission"),
               source=source)
    return name


def _track(t: dict, where: str):
    """The keyframe track of a shape or camera table, or None when it has no keyframes."""
    from .animation import Track, parse_keyframes
    from .transforms import _vec3

    if "keyframes" not in t:
        if "pivot" in t:
            raise SceneError(f"{where}: pivot: given without keyframes")
        return None
    track = parse_keyframes(t["keyframes"], where)
    try:
        pivot = tuple(_vec3(t.get("pivot", [0, 0, 0]), "pivot"))
    except ValueError as exc:
        raise SceneError(f"{where}: {exc}") from None
    return Track(track.keys, pivot)


def _animation(doc: dict, tracks: dict, camera_track, source: str):
    from .animation import Animation

    table = doc.get("animation")
    if table is None:
        if tracks or camera_track is not None:
            raise SceneError(f"{source}: animation: keyframes need an [animation] table "
                             f"(start, end, fps)")
        return None
    if not isinstance(table, dict):
        raise SceneError(f"{source}: animation: must be a table, got {table!r}")
    _check_keys(table, _ANIMATION_KEYS, f"{source}: [animation]")
    for k in ("start", "end"):
        v = table.get(k, 0)
        if isinstance(v, bool) or not isinstance(v, int):
            raise SceneError(f"{source}: [animation]: {k} must be an integer frame, got {v!r}")
    fps = table.get("fps", 24.0)
    if isinstance(fps, bool) or not isinstance(fps, (int, float)):
        raise SceneError(f"{source}: [animation]: fps must be a number, got {fps!r}")
    try:
        return Animation(table.get("start", 0), table.get("end", 0), float(fps), tracks,
                         camera_track)
    except SceneError as exc:
        raise SceneError(f"{source}: [animation]: {exc}") from None


def _emitter(t: dict, base: Path, where: str) -> Emitter:
    kind = _typed(t, _EMITTER_KEYS, where)
    _check_keys(t, _EMITTER_KEYS[kind] | {"type"}, where)
    try:
        if kind == "point":
            return point_light(t["position"], t["intensity"])
        if kind == "spot":
            pos = t["position"]
            if ("target" in t) == ("direction" in t):
                raise SceneError(f"{where}: spot needs exactly one of target, direction")
            d = t["direction"] if "direction" in t else np.subtract(t["target"], pos)
            cut = float(t.get("cutoff_angle", 20.0))
            return Emitter("spot", radiance=t["intensity"], position=pos, direction=d,
                           cutoff_angle=cut, beam_width=float(t.get("beam_width", 0.75 * cut)))
        filename = None
        if "file" in t:
            path = _resolve(base, t["file"], where)
            if not path.is_file():
                raise SceneError(f"{where}: file: environment map {str(path)!r} not found")
            filename = str(path)
        m = parse_transform(t.get("transform", []), where)
        return environment_light(t.get("radiance", [1.0, 1.0, 1.0]), filename,
                                 float(t.get("scale", 1.0)), m)
    except KeyError as exc:
        raise SceneError(f"{where}: missing key {exc.args[0]!r}") from None
    except SceneError as exc:
        if str(exc).startswith(where):
            raise
        raise SceneError(f"{where}: {exc}") from None


def scene_from_dict(doc: dict, source: str = "<dict>", base: Optional[Path] = None) -> Scene:
    """A Scene from the parsed TOML document ``doc``; ``base`` resolves relative files."""
    base = Path(base) if base is not None else Path.cwd()
    _check_keys(doc, {"name", "camera", "material", "shape", "emitter", "animation"}, source)
    b = SceneBuilder(str(doc.get("name", Path(source).stem)))
    cam = doc.get("camera")
    if not isinstance(cam, dict):
        raise SceneError(f"{source}: camera: a [camera] table is required")
    _check_keys(cam, _CAMERA_KEYS | _ANIMATED_KEYS, f"{source}: [camera]")
    camera_track = _track(cam, f"{source}: [camera]")
    try:
        b.camera = Camera(**{k: v for k, v in cam.items() if k not in _ANIMATED_KEYS})
    except SceneError as exc:
        raise SceneError(f"{source}: [camera]: {exc}") from None
    for i, t in enumerate(doc.get("material", [])):
        b.add_material(_material(t, f"{source}: material[{i}]"))
    tracks = {}
    for i, t in enumerate(doc.get("shape", [])):
        where = f"{source}: shape[{i}]"
        name = _shape(b, t, i, base, where)
        track = _track(t, where)
        if track is not None:
            if name in tracks:
                raise SceneError(f"{where}: name: {name!r} is animated twice (names of "
                                 f"animated shapes must be unique)")
            tracks[name] = track
    for i, t in enumerate(doc.get("emitter", [])):
        b.add_emitter(_emitter(t, base, f"{source}: emitter[{i}]"))
    scene = b.build()
    animation = _animation(doc, tracks, camera_track, source)
    if animation is None:
        return scene
    names = [s.name for s in scene.shapes]
    for name in tracks:
        if names.count(name) > 1:
            raise SceneError(f"{source}: shape: name {name!r} is animated but {names.count(name)}"
                             f" shapes have it (names of animated shapes must be unique)")
    return dataclasses.replace(scene, animation=animation)


def load_toml_scene(path) -> Scene:
    """Load a scene file in the project's TOML format."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: scene file not found")
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    return scene_from_dict(doc, str(path), path.resolve().parent)


def _fmt(x) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        return repr(float(x))  # shortest text that reads back to the same float32/float64
    if isinstance(x, str):
        return json.dumps(x)
    return "[" + ", ".join(_fmt(y) for y in x) + "]"


def _rows(a: np.ndarray) -> str:
    return "[\n" + "".join(f"  {_fmt(r.tolist())},\n" for r in a) + "]"


def scene_to_toml(scene: Scene, base: Optional[Path] = None) -> str:
    """The TOML text of ``scene``; environment map paths are written relative to ``base``."""
    c = scene.camera
    out = [f"name = {_fmt(scene.name)}", "", "[camera]"]
    out += [f"{k} = {_fmt(getattr(c, k))}" for k in ("eye", "target", "up", "fov", "width",
                                                      "height")]
    for m in scene.materials:
        out += ["", "[[material]]", f"name = {_fmt(m.name)}"]
        if m.lobe == "none":
            out += ['type = "lambert"', f"albedo = {_fmt(m.diffuse)}"]
            continue
        out += [f"type = {_fmt(m.lobe)}", f"diffuse = {_fmt(m.diffuse)}",
                f"specular = {_fmt(m.specular)}"]
        out += [f"exponent = {_fmt(m.exponent)}"] if m.lobe == "phong" else \
            [f"alpha = {_fmt(m.alpha)}"]
        if m.lobe == "ggx":
            out.append(f"fresnel = {_fmt(m.fresnel)}")
    have_normals = []
    if scene.normals is not None:
        have_normals = [bool(np.any(scene.normals[s.vertices])) for s in scene.shapes]
        if not any(have_normals):
            have_normals[0] = True  # keep the (all-zero) normals array through the round trip
    for i, s in enumerate(scene.shapes):
        out += ["", "[[shape]]", f"name = {_fmt(s.name)}", 'type = "triangles"',
                f"material = {_fmt(scene.materials[s.material].name)}"]
        if s.emitter >= 0:
            out.append(f"emission = {_fmt(scene.emitters[s.emitter].radiance)}")
        out.append(f"vertices = {_rows(scene.vertices[s.vertices])}")
        out.append(f"triangles = {_rows(scene.triangles[s.triangles] - s.vertex_start)}")
        if have_normals and have_normals[i]:
            out.append(f"normals = {_rows(scene.normals[s.vertices])}")
    for e in scene.emitters:
        if e.kind == "area":
            continue
        out += ["", "[[emitter]]", f"type = {_fmt(e.kind)}"]
        if e.kind == "point":
            out += [f"position = {_fmt(e.position)}", f"intensity = {_fmt(e.radiance)}"]
        elif e.kind == "spot":
            out += [f"position = {_fmt(e.position)}", f"direction = {_fmt(e.direction)}",
                    f"intensity = {_fmt(e.radiance)}", f"cutoff_angle = {_fmt(e.cutoff_angle)}",
                    f"beam_width = {_fmt(e.beam_width)}"]
        else:
            out += [f"radiance = {_fmt(e.radiance)}", f"scale = {_fmt(e.scale)}"]
            if e.filename is not None:
                f = Path(e.filename)
                if base is not None:
                    f = Path(os.path.relpath(f.resolve(), Path(base).resolve()))
                out.append(f"file = {_fmt(f.as_posix())}")
            if e.to_world != IDENTITY16:
                out.append(f"transform = [{{matrix = {_fmt(e.to_world)}}}]")
    return "\n".join(out) + "\n"


def save_scene(scene: Scene, path) -> Path:
    """Write ``scene`` as a TOML scene file, atomically (temporary file, then rename)."""
    from ..imageio.atomic import atomic_path

    path = Path(path)
    text = scene_to_toml(scene, path.resolve().parent)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
