"""Scenes: meshes, materials, emitters and camera as flat numpy arrays; file loaders."""
from .builder import SceneBuilder
from .builtin import builtin_scene, list_builtin_scenes, load_scene
from .camera import Camera
from .emitters import Emitter, area_light, environment_light, point_light, spot_light
from .errors import SceneError
from .format import load_toml_scene, save_scene, scene_from_dict, scene_to_toml
from .materials import Material, ggx, lambert, material_table, phong, ward
from .mitsuba import load_mitsuba_scene, load_mitsuba_string
from .model import Scene, ShapeInfo

__all__ = ["Camera", "Emitter", "Material", "Scene", "SceneBuilder", "SceneError", "ShapeInfo",
           "area_light", "builtin_scene", "environment_light", "ggx", "lambert",
           "list_builtin_scenes", "load_mitsuba_scene", "load_mitsuba_string", "load_scene",
           "load_toml_scene", "material_table", "phong", "point_light", "save_scene",
           "scene_from_dict", "scene_to_toml", "spot_light", "ward"]
