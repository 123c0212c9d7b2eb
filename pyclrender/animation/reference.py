"""The path tracer's view of a relit frame: the scene of one frame with the run-time lights as its
only emitters (the scene's own lights switched off), rendered to direct light plus exactly one
bounce (``max_depth = 2``): the total-error reference of animation relighting.

Every sample goes through its pixel's centre, as the view samples (one first hit a pixel) do: a
jittered, box-filtered reference differs from point-sampled pixels at every silhouette and shadow
edge (at 64 x 36 that alone was a 23 % relative RMSE of the direct light and most of the
indirect's distance to the dense tensor).

Point and spot lights map to the renderer's own (same spot falloff); an area light becomes an
emissive rectangle with a black backing, which, unlike the run-time light, is geometry: it can
shadow (a difference the comparison includes)."""
from __future__ import annotations

import dataclasses

import numpy as np

from ..integrators.pathtracer import PathTracer
from ..scene.emitters import Emitter, point_light
from ..scene.materials import lambert


def scene_with_lights(frame_scene, lights, t: float):
    """``frame_scene`` lit by ``lights`` (at frame ``t``) alone."""
    emitters = [dataclasses.replace(e, radiance=(0.0, 0.0, 0.0)) for e in frame_scene.emitters]
    verts, tris = [frame_scene.vertices], [frame_scene.triangles]
    tmat, temit = [frame_scene.triangle_material], [frame_scene.triangle_emitter]
    materials = list(frame_scene.materials)
    n_v = len(frame_scene.vertices)
    black = None
    for light in lights:
        lt = light.at(t)
        if lt.kind == "point":
            emitters.append(point_light(lt.position, lt.color))
        elif lt.kind == "spot":
            emitters.append(Emitter("spot", radiance=lt.color, position=lt.position,
                                    direction=lt.direction, cutoff_angle=lt.cone,
                                    beam_width=lt.cone - lt.falloff))
        else:
            if black is None:
                materials.append(lambert("dti-area-light-backing", (0.0, 0.0, 0.0)))
                black = len(materials) - 1
            u, v = lt.frame_basis()
            c = np.asarray(lt.position)
            quad = np.array([c - u - v, c + u - v, c + u + v, c - u + v], np.float32)
            f = np.array([[0, 1, 2], [0, 2, 3]])
            if np.cross(quad[1] - quad[0], quad[2] - quad[0]) @ np.asarray(lt.direction) < 0:
                f = f[:, ::-1]                       # emit on the light's side
            emitters.append(Emitter("area", radiance=lt.color))
            verts.append(quad)
            tris.append((f + n_v).astype(np.int32))
            tmat.append(np.full(2, black, np.int32))
            temit.append(np.full(2, len(emitters) - 1, np.int32))
            n_v += 4
    normals = frame_scene.normals
    if normals is not None:
        normals = np.concatenate([normals, np.zeros((n_v - len(normals), 3), np.float32)])
    return dataclasses.replace(
        frame_scene, vertices=np.concatenate(verts).astype(np.float32),
        triangles=np.concatenate(tris).astype(np.int32),
        triangle_material=np.concatenate(tmat).astype(np.int32),
        triangle_emitter=np.concatenate(temit).astype(np.int32), materials=materials,
        emitters=emitters, normals=normals)


def path_traced_one_bounce(rt, frame_scene, lights, t: float, spp: int, seed: int = 0) -> dict:
    """Layers of the path tracer (direct, and indirect after exactly one more bounce)."""
    scene = scene_with_lights(frame_scene, lights, t)
    return PathTracer(rt, scene, seed=seed, max_depth=2, pixel_centres=True).run(spp=spp).layers
