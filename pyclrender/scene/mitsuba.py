"""A loader for the common subset of Mitsuba 3's XML scene format.

Supported (anything else is a SceneError naming the element and its line):
shapes ``obj``, ``ply``, ``serialized``, ``rectangle``, ``cube``, ``sphere`` (tessellated);
bsdfs ``diffuse``, ``roughconductor`` and ``conductor`` (as GGX; a named ``material`` by its
complex IOR, reduced to Schlick's Fresnel of the same normal-incidence reflectance; the smooth one
at the smallest roughness, with a warning), ``twosided`` (unwrapped: our surfaces are two-sided
anyway), ``roughplastic`` and ``plastic`` (Mitsuba's model: a GGX dielectric coating over the
diffuse base, :mod:`pyclrender.core.roughplastic`; the smooth one at the smallest roughness);
emitters ``area`` (inside a shape, or defined once with an id and ``<ref>``-ed),
``point``, ``spot``, ``envmap``, ``constant``; sensor ``perspective`` with an ``hdrfilm``, its
``sample_count`` kept as the scene's samples per pixel; integrators ``path`` and ``direct``
(their ``max_depth`` kept); ``rgb`` and ``spectrum`` values (:mod:`.spectra`); ``<default>``,
``$name``, ``<include>`` and ``<path>`` (:mod:`.mitsuba_files`); ``<ref id>``. The ``independent``
sampler is ours; other samplers and reconstruction filters other than ``box`` converge to the
same image and are replaced with a warning. Defaults follow the Mitsuba 3 plugin reference.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from . import shapes
from .builder import SceneBuilder
from .camera import Camera
from .emitters import Emitter, area_light, environment_light
from .errors import SceneError
from .materials import Material, ggx, lambert, roughplastic
from .meshes import load_mesh_file
from .mitsuba_files import FileResolver, expand, parse_file
from .model import Scene
from .serialized import load_serialized
from .spectra import CONDUCTORS, conductor_f0, parse_spectrum, spectrum_to_rgb
from .xmltree import Node, parse_xml, property_value

_PROPS = ("float", "integer", "boolean", "string", "rgb", "spectrum", "point", "vector",
          "transform")
_SKIPPED = ("sampler", "rfilter")
# Named indices of refraction from Mitsuba's table (those plastics are usually given with).
_IOR = {"vacuum": 1.0, "air": 1.000277, "water": 1.333, "acrylic glass": 1.49,
        "polypropylene": 1.49, "bk7": 1.5046, "pet": 1.575, "diamond": 2.419}


class _Plugin:
    """A plugin element's properties and sub-objects, with checks that name the line."""

    def __init__(self, node: Node, loader: "_Loader", allowed: dict):
        self.node, self.src = node, node.src
        self.kind = node.get("type")
        self.where = f"{node.src}:{node.line}: <{node.tag} type=\"{self.kind}\">"
        self.props, self.objects = {}, []
        for c in node.children:
            if c.tag in _PROPS:
                name = c.get("name")
                if name not in allowed:
                    raise SceneError(f"{c.src}:{c.line}: unsupported parameter "
                                     f"{name!r} of <{node.tag} type=\"{self.kind}\"> "
                                     f"(supported: {sorted(allowed)})")
                if c.tag not in allowed[name]:
                    raise SceneError(f"{c.src}:{c.line}: parameter {name!r} must be one "
                                     f"of {allowed[name]}, got <{c.tag}>")
                if c.tag == "spectrum":
                    wl, v = parse_spectrum(c.get("value", ""), f"{c.src}:{c.line}: <spectrum "
                                           f"name=\"{name}\">")
                    self.props[name] = spectrum_to_rgb(wl, v, emitter=node.tag == "emitter")
                else:
                    self.props[name] = property_value(c, node.src)
            else:
                self.objects.append(c)

    def get(self, name: str, default=None):
        return self.props.get(name, default)


_COLOR = ("rgb", "spectrum", "float")
_MATRIX = ("transform",)


class _Loader:
    def __init__(self, source: str, files: FileResolver):
        self.src, self.files = source, files
        self.b = SceneBuilder(Path(source).stem)
        self.bsdfs: dict = {}
        self.area_emitters: dict = {}   # id -> radiance of area emitters defined once
        self.spp = self.max_depth = None

    def unsupported(self, node: Node, context: str = ""):
        desc = f"<{node.tag}" + (f" type=\"{node.get('type')}\"" if "type" in node.attrs else "")
        raise SceneError(f"{node.src}:{node.line}: unsupported element {desc}>" + context)

    # --- bsdfs ------------------------------------------------------------------------------
    def located(self, node: Node, make):
        """``make()``, with a SceneError that lacks a place prefixed by ``node``'s line."""
        try:
            return make()
        except SceneError as exc:
            if re.match(r"\S+:\d+: ", str(exc)):
                raise
            desc = f"<{node.tag} type=\"{node.get('type')}\">"
            raise SceneError(f"{node.src}:{node.line}: {desc}: {exc}") from None

    def bsdf(self, node: Node) -> Material:
        return self.located(node, lambda: self._bsdf(node))

    def _bsdf(self, node: Node) -> Material:
        kind = node.get("type")
        name = node.get("id") or f"bsdf-line{node.line}"
        if kind == "twosided":
            p = _Plugin(node, self, {})
            inner = [c for c in p.objects if c.tag in ("bsdf", "ref")]
            if len(inner) != 1 or len(p.objects) != 1:
                raise SceneError(f"{p.where}: twosided with {len(inner)} nested bsdfs is "
                                 f"unsupported (one bsdf for both sides only)")
            m = self.resolve_bsdf(inner[0])
            return Material(name, m.diffuse, m.specular, m.exponent, m.alpha, m.lobe, m.fresnel)
        if kind == "diffuse":
            p = _Plugin(node, self, {"reflectance": _COLOR})
            self.no_objects(p)
            return lambert(name, self.rgb(p, "reflectance", 0.5))
        if kind in ("roughconductor", "conductor"):
            rough = {"alpha": ("float",), "alpha_u": ("float",), "alpha_v": ("float",),
                     "distribution": ("string",), "sample_visible": ("boolean",)}
            p = _Plugin(node, self, {"material": ("string",), "specular_reflectance": _COLOR,
                                     "eta": _COLOR, "k": _COLOR}
                        | (rough if kind == "roughconductor" else {}))
            self.no_objects(p)
            alpha = self.alpha(p) if kind == "roughconductor" else self.smooth(p)
            ks = self.rgb(p, "specular_reflectance", 1.0)
            if p.get("eta") is not None or p.get("k") is not None:
                f0 = conductor_f0(self.rgb(p, "eta", 0.0), self.rgb(p, "k", 1.0))
            else:
                material = p.get("material", "Cu")   # Mitsuba's default conductor is copper
                if material == "none":   # a perfect mirror times specular_reflectance
                    return ggx(name, ks, alpha, "none")
                if material not in CONDUCTORS:
                    raise SceneError(f"{p.where}: material {material!r} is not a known "
                                     f"conductor (one of {sorted(CONDUCTORS)} or none)")
                f0 = conductor_f0(*CONDUCTORS[material])
            return ggx(name, np.clip(ks * f0, 0.0, 1.0), alpha, "schlick")
        if kind in ("roughplastic", "plastic"):
            p = _Plugin(node, self, {"alpha": ("float",), "distribution": ("string",),
                                     "int_ior": ("float", "string"),
                                     "ext_ior": ("float", "string"),
                                     "diffuse_reflectance": _COLOR,
                                     "specular_reflectance": _COLOR,
                                     "nonlinear": ("boolean",), "sample_visible": ("boolean",)})
            self.no_objects(p)
            eta = self.ior(p, "int_ior", 1.49) / self.ior(p, "ext_ior", 1.000277)
            alpha = self.alpha(p) if kind == "roughplastic" else self.smooth(p)
            return roughplastic(name, self.rgb(p, "diffuse_reflectance", 0.5), alpha, eta,
                                self.rgb(p, "specular_reflectance", 1.0),
                                p.get("nonlinear", False))
        self.unsupported(node)

    def is_emitter(self, p: _Plugin) -> bool:
        return any(c.tag == "emitter" or (c.tag == "ref" and c.get("id") in self.area_emitters)
                   for c in p.objects)

    def resolve(self, p: _Plugin) -> Path:
        return self.files.resolve(p.get("filename", ""), p.node)

    def no_objects(self, p: _Plugin):
        if p.objects:
            self.unsupported(p.objects[0], f" inside {p.where.split(': ', 1)[1]}")

    def rgb(self, p: _Plugin, name: str, default: float) -> np.ndarray:
        v = np.asarray(p.get(name, default), dtype=np.float64).reshape(-1)
        return np.repeat(v, 3) if v.size == 1 else v

    def alpha(self, p: _Plugin) -> float:
        dist = p.get("distribution", "beckmann")
        if dist not in ("ggx", "beckmann"):
            raise SceneError(f"{p.where}: distribution {dist!r} is unsupported")
        if dist == "beckmann":
            warnings.warn(f"{p.where}: Beckmann distribution approximated by GGX of the same "
                          f"alpha", stacklevel=4)
        au, av = p.get("alpha_u"), p.get("alpha_v")
        if au is not None or av is not None:
            if au != av:
                raise SceneError(f"{p.where}: anisotropic roughness alpha_u={au}, alpha_v={av} "
                                 f"is unsupported")
            return float(au)
        return float(p.get("alpha", 0.1))

    def smooth(self, p: _Plugin) -> float:
        """A smooth interface as the sharpest GGX lobe the material table allows."""
        from ..core.material import ALPHA_MIN
        warnings.warn(f"{p.where}: a smooth (delta) interface is approximated by GGX of alpha "
                      f"{ALPHA_MIN:g}", stacklevel=4)
        return ALPHA_MIN

    def ior(self, p: _Plugin, name: str, default: float) -> float:
        v = p.get(name, default)
        if isinstance(v, str):
            if v.lower() not in _IOR:
                raise SceneError(f"{p.where}: {name} {v!r} is not a known material "
                                 f"(one of {sorted(_IOR)}, or a number)")
            v = _IOR[v.lower()]
        return float(v)

    def resolve_bsdf(self, node: Node) -> Material:
        if node.tag == "ref":
            rid = node.get("id")
            if rid not in self.bsdfs:
                raise SceneError(f"{node.src}:{node.line}: <ref id=\"{rid}\">: no bsdf with "
                                 f"that id is defined above")
            return self.bsdfs[rid]
        return self.bsdf(node)

    def material_name(self, node: Node) -> str:
        """Name of a shape's bsdf: a ref's target, or an inline bsdf now added to the table."""
        if node.tag == "ref":
            return self.resolve_bsdf(node).name
        m = self.bsdf(node)
        self.b.add_material(m)
        if node.get("id") is not None:
            self.bsdfs[m.name] = m
        return m.name

    # --- shapes -----------------------------------------------------------------------------
    def shape(self, node: Node) -> None:
        kind = node.get("type")
        common = {"to_world": _MATRIX, "flip_normals": ("boolean",)}
        extra = {"obj": {"filename": ("string",), "face_normals": ("boolean",),
                         "flip_tex_coords": ("boolean",)},
                 "ply": {"filename": ("string",), "face_normals": ("boolean",)},
                 "serialized": {"filename": ("string",), "shape_index": ("integer",),
                                "face_normals": ("boolean",)},
                 "rectangle": {}, "cube": {},
                 "sphere": {"center": ("point",), "radius": ("float",)}}
        if kind not in extra:
            self.unsupported(node)
        p = _Plugin(node, self, common | extra[kind])
        material, emission, source = None, None, f"{node.src}:{node.line}"
        sphere = None
        for c in p.objects:
            if c.tag == "ref" and c.get("id") in self.area_emitters and emission is None:
                emission = self.area_emitters[c.get("id")]
            elif c.tag in ("bsdf", "ref") and material is None:
                material = self.material_name(c)
            elif c.tag == "emitter" and c.get("type") == "area" and emission is None:
                emission = self.area_emitter(c)
            else:
                self.unsupported(c, f" inside <shape type=\"{kind}\">")
        if material is None:  # Mitsuba's default bsdf: diffuse 0.5, black on an emitter
            material, albedo = ("default-emitter", 0.0) if emission is not None \
                else ("default-diffuse", 0.5)
            if not self.b.has_material(material):
                self.b.add_material(lambert(material, albedo))
        m = p.get("to_world", np.eye(4))
        if kind in ("obj", "ply"):
            path = self.resolve(p)
            v, f, n = load_mesh_file(path, face_normals=p.get("face_normals", False))
            source = str(path)
        elif kind == "serialized":
            path = self.resolve(p)
            v, f, n = load_serialized(path, p.get("shape_index", 0))
            if p.get("face_normals", False):
                n = None
            source = f"{path}[{p.get('shape_index', 0)}]"
        elif kind == "sphere":
            radius = p.get("radius", 1.0)
            if radius <= 0:
                raise SceneError(f"{p.where}: radius must be > 0, got {radius}")
            # finer for lights: the inscribed mesh emits a little less than the true sphere
            v, f, n = shapes.sphere(p.get("center", (0, 0, 0)), radius,
                                    4 if self.is_emitter(p) else 3)
            lin = m[:3, :3]
            k = abs(np.linalg.det(lin)) ** (1 / 3)
            if np.allclose(lin.T @ lin, k * k * np.eye(3), rtol=1e-6, atol=1e-12):
                # a similarity keeps it a sphere: lights sample the cone it subtends
                sphere = (tuple(m[:3, :3] @ np.asarray(p.get("center", (0, 0, 0)), float)
                                + m[:3, 3]), float(radius * k))
        else:
            v, f, n = getattr(shapes, kind)()
        name = node.get("id") or f"{kind}-line{node.line}"
        self.b.add_mesh(name, v, f, material, transform=m, normals=n, emission=emission,
                        source=source, sphere=sphere)

    # --- emitters and sensor ----------------------------------------------------------------
    def area_emitter(self, node: Node) -> tuple:
        q = _Plugin(node, self, {"radiance": _COLOR})
        self.no_objects(q)
        return self.located(node, lambda: area_light(self.rgb(q, "radiance", 1.0))).radiance

    def emitter(self, node: Node) -> None:
        kind = node.get("type")
        if kind == "area" and node.get("id") is not None:   # attached where a shape refs it
            self.area_emitters[node.get("id")] = self.area_emitter(node)
            return
        if kind == "point":
            p = _Plugin(node, self, {"position": ("point",), "intensity": _COLOR,
                                     "to_world": _MATRIX})
            pos = p.get("position", p.get("to_world", np.eye(4))[:3, 3])
            e = Emitter("point", radiance=self.rgb(p, "intensity", 1.0), position=pos)
        elif kind == "spot":
            p = _Plugin(node, self, {"intensity": _COLOR, "to_world": _MATRIX,
                                     "cutoff_angle": ("float",), "beam_width": ("float",)})
            m = p.get("to_world", np.eye(4))
            cut = p.get("cutoff_angle", 20.0)
            e = Emitter("spot", radiance=self.rgb(p, "intensity", 1.0), position=m[:3, 3],
                        direction=m[:3, 2], cutoff_angle=cut,
                        beam_width=p.get("beam_width", 0.75 * cut))
        elif kind == "envmap":
            p = _Plugin(node, self, {"filename": ("string",), "scale": ("float",),
                                     "to_world": _MATRIX})
            path = self.resolve(p)
            if not path.is_file():
                raise SceneError(f"{p.where}: filename: environment map {str(path)!r} not found")
            e = environment_light(filename=str(path), scale=p.get("scale", 1.0),
                                  to_world=p.get("to_world", np.eye(4)))
        elif kind == "constant":
            p = _Plugin(node, self, {"radiance": _COLOR})
            e = environment_light(radiance=self.rgb(p, "radiance", 1.0))
        else:
            self.unsupported(node, " (area emitters go inside a shape, or get an id for a shape "
                                   "to <ref>)" if kind == "area" else "")
        self.no_objects(p)
        self.b.add_emitter(e)

    def sensor(self, node: Node) -> None:
        if node.get("type") != "perspective":
            self.unsupported(node)
        p = _Plugin(node, self, {"fov": ("float",), "fov_axis": ("string",),
                                 "to_world": _MATRIX, "near_clip": ("float",),
                                 "far_clip": ("float",), "focus_distance": ("float",)})
        width, height = 768, 576  # hdrfilm's defaults
        for c in p.objects:
            if c.tag == "film" and c.get("type") == "hdrfilm":
                f = _Plugin(c, self, {"width": ("integer",), "height": ("integer",),
                                      "pixel_format": ("string",),
                                      "component_format": ("string",),
                                      "file_format": ("string",)})
                width, height = f.get("width", width), f.get("height", height)
                for o in f.objects:
                    if o.tag != "rfilter":
                        self.unsupported(o)
                    if o.get("type") != "box":
                        warnings.warn(f"{o.src}:{o.line}: <rfilter type=\"{o.get('type')}\"> "
                                      f"is replaced by the box filter (the pixel's own samples "
                                      f"only: slightly sharper and noisier than Mitsuba's)",
                                      stacklevel=3)
            elif c.tag == "sampler":
                self.sampler(c)
            else:
                self.unsupported(c, " inside <sensor>")
        m = p.get("to_world", np.eye(4))
        if np.linalg.det(m[:3, :3]) < 0:
            warnings.warn(f"{p.where}: a mirroring to_world is not kept: the image will be the "
                          f"mirror image of Mitsuba's", stacklevel=3)
        eye, forward, up = m[:3, 3], m[:3, 2], m[:3, 1]
        fov = vertical_fov(p.get("fov", 39.3077), p.get("fov_axis", "x"), width, height, p.where)
        self.b.camera = Camera(tuple(eye), tuple(eye + forward / np.linalg.norm(forward)),
                               tuple(up), fov, width, height)

    def sampler(self, node: Node) -> None:
        p = _Plugin(node, self, {"sample_count": ("integer",), "seed": ("integer",),
                                 "jitter": ("boolean",), "dimension": ("integer",),
                                 "scramble": ("integer",)})
        self.no_objects(p)
        if p.kind != "independent":
            warnings.warn(f"{p.where}: sampled by the independent sampler (the same image, "
                          f"with more noise than stratified patterns)", stacklevel=3)
        spp = p.get("sample_count", 4)
        if spp < 1:
            raise SceneError(f"{p.where}: sample_count must be >= 1, got {spp}")
        self.spp = spp

    def integrator(self, node: Node) -> None:
        if node.get("type") not in ("path", "direct"):
            self.unsupported(node, " (path and direct only)")
        p = _Plugin(node, self, {"max_depth": ("integer",), "rr_depth": ("integer",),
                                 "hide_emitters": ("boolean",), "emitter_samples": ("integer",),
                                 "bsdf_samples": ("integer",)})
        self.no_objects(p)
        if p.get("hide_emitters", False):
            raise SceneError(f"{p.where}: hide_emitters=true is unsupported")
        depth = 2 if p.kind == "direct" else p.get("max_depth", -1)
        if depth == 0 or depth < -1:
            raise SceneError(f"{p.where}: max_depth must be -1 or >= 1, got {depth}")
        # Mitsuba counts the camera segment: its depth 1 is emission seen directly, 2 is direct
        # light; our max_depth counts bounces after the camera hit.
        self.max_depth = None if depth == -1 else depth - 1

    def scene(self, root: Node) -> Scene:
        if root.tag != "scene":
            raise SceneError(f"{root.src}:{root.line}: the root element must be <scene>, "
                             f"got <{root.tag}>")
        for c in root.children:
            if c.tag == "default" or c.tag in _SKIPPED:
                continue
            if c.tag == "integrator":
                self.located(c, lambda: self.integrator(c))
                continue
            if c.tag == "bsdf":
                if c.get("id") is None:
                    raise SceneError(f"{c.src}:{c.line}: a top-level <bsdf> needs an id")
                m = self.bsdf(c)
                self.bsdfs[m.name] = m
                self.b.add_material(m)
            elif c.tag == "shape":
                self.located(c, lambda: self.shape(c))
            elif c.tag == "emitter":
                self.located(c, lambda: self.emitter(c))
            elif c.tag == "sensor":
                self.located(c, lambda: self.sensor(c))
            else:
                self.unsupported(c)
        self.b.spp, self.b.max_depth = self.spp, self.max_depth
        return self.b.build()


def vertical_fov(fov: float, axis: str, width: int, height: int, where: str) -> float:
    """Mitsuba's ``fov`` along ``fov_axis`` as the vertical field of view in degrees."""
    if axis == "smaller":
        axis = "x" if width < height else "y"
    elif axis == "larger":
        axis = "x" if width > height else "y"
    if axis == "y":
        return float(fov)
    t = np.tan(np.radians(fov) / 2)
    if axis == "x":
        t *= height / width
    elif axis == "diagonal":
        t *= height / np.hypot(width, height)
    else:
        raise SceneError(f"{where}: fov_axis {axis!r} is unknown (x, y, diagonal, smaller, "
                         f"larger)")
    return float(np.degrees(2 * np.arctan(t)))


def load_mitsuba_string(text: str, source: str = "<string>", base=None, **params) -> Scene:
    """A Scene from Mitsuba 3 XML ``text``; ``params`` override its ``<default>`` values."""
    files = FileResolver()
    files.bases[source] = Path(base) if base is not None else Path.cwd()
    return _load(parse_xml(text, source), source, files, params)


def load_mitsuba_scene(path, **params) -> Scene:
    """Load a Mitsuba 3 XML scene file; relative file names resolve beside it (and its paths)."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: scene file not found")
    files = FileResolver()
    return _load(parse_file(path, files), str(path), files, params)


def _load(root: Node, source: str, files: FileResolver, params: dict) -> Scene:
    values = {k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in params.items()}
    expand(root, values, files)
    return _Loader(source, files).scene(root)
