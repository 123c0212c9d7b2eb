"""The Python front door: one call from a scene, a mesh or a transfer to a result.

Every function takes ``device``: None (PYOPENCL_CTX, else a GPU, else PoCL), a device spec string
as ``--device`` takes (an index or a substring: ``"pocl"``, ``"gpu"``), or an open
:class:`~pyclrender.device.Runtime`, which is used as it is and left open (hold one in a ``with``
block to share its built programs between calls). A runtime the function opens it also closes.

Errors are the CLI's: a ``ValueError`` (or a subclass such as ``SceneError``) naming the file,
field or value for bad input; ``NoOpenCLError`` without an OpenCL platform.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator, Optional, Union

import numpy as np

PathLike = Union[str, os.PathLike]


@contextlib.contextmanager
def _runtime(device) -> Iterator:
    """The runtime for ``device``: a given Runtime as is, else one opened here and closed after."""
    from .device import Runtime, get_runtime

    if isinstance(device, Runtime):
        yield device
        return
    if device is not None and not isinstance(device, str):
        raise ValueError(f"device={device!r}: expected None, a device spec string or a Runtime")
    rt = get_runtime(device)
    try:
        yield rt
    finally:
        rt.close()


def runtime(device=None):
    """An open :class:`~pyclrender.device.Runtime` for ``device`` (None, an index or a name
    substring, as ``--device``); use it in a ``with`` block and hand it to the other functions."""
    from .device import get_runtime

    return get_runtime(device)


def devices() -> list:
    """Every OpenCL device as a dict (platform, name, type, compute units, memory, fp64, version,
    ``index`` for ``device=``, and ``default``); NoOpenCLError when there is no platform."""
    from .device import describe_all

    return describe_all()


def load_scene(path_or_name, **overrides):
    """A :class:`~pyclrender.scene.Scene` from a built-in name (``pyclrender render --list``), a
    ``.toml`` scene file or a Mitsuba 3 ``.xml`` file; ``width``/``height`` override the camera."""
    from .scene import load_scene as _load

    return _load(path_or_name, **overrides)


def render(scene, spp: Optional[int] = None, integrator: str = "path",
           effort: Optional[float] = None, *, seconds: Optional[float] = None, seed: int = 0,
           width: Optional[int] = None, height: Optional[int] = None, device=None) -> dict:
    """Render ``scene`` (a Scene, a built-in name or a scene file) and return its buffers.

    Parameters
    ----------
    spp : int, optional
        Path-tracer samples per pixel (default 64 unless ``seconds`` is given).
    integrator : {"path", "mc", "shrc", "sdrc"}, default="path"
        The glossy term by this method, everything else by the path tracer (as ``bench glossy``).
    effort : float, optional
        The glossy method's quality parameter (default 8; not for ``path``).
    seconds : float, optional
        Path-trace for this long instead of to ``spp``.
    width, height : int, optional
        Resolution (the other side follows the camera's aspect).

    Returns
    -------
    dict of name -> float32 ndarray: ``beauty``, ``direct``, ``indirect``, ``glossy_indirect``,
    ``normal`` (H, W, 3) and ``depth`` (H, W).
    """
    from .glossy.compose import render_with

    if not hasattr(scene, "camera"):
        scene = load_scene(scene)
    if width or height:
        cam = scene.camera
        w = width or max(1, round(height * cam.aspect))
        h = height or max(1, round(width / cam.aspect))
        scene = scene.with_resolution(w, h)
    if spp is None and seconds is None:
        spp = 64
    with _runtime(device) as rt:
        result = render_with(rt, scene, integrator, spp=spp, seconds=seconds, effort=effort,
                             seed=seed)
    return dict(result.layers)


def _mesh(mesh):
    from .prt.mesh import PRTMesh, load_prt_mesh, prt_mesh

    if isinstance(mesh, PRTMesh):
        return mesh
    if isinstance(mesh, (str, os.PathLike)):
        return load_prt_mesh(mesh)
    if isinstance(mesh, tuple) and len(mesh) == 2:
        return prt_mesh(*mesh, source="array")
    raise ValueError(f"mesh must be a file path, a PRTMesh or (vertices, triangles), got "
                     f"{type(mesh).__name__}")


def precompute(mesh, output: PathLike, *, type: str = "diffuse", order: int = 5,
               material: Optional[str] = None, bounces: int = 0, samples: int = 1024,
               albedo: Optional[float] = None, specular: float = 0.8, shadowed: bool = True,
               seed: int = 0, device=None, client=None):
    """PRT transfer of ``mesh`` (a file path, a PRTMesh, or (vertices, triangles)) into the folder
    ``output`` (``NAME.prt``; an interrupted run resumes), as ``pyclrender precompute`` does.

    ``client``: a ``distributed.Client``; the blocks of vertices then run on its workers, each
    opening ``device`` (a spec string or None), and the bytes are the same.

    Returns the loaded :class:`~pyclrender.prt.storage.PRTData` (``.transfer`` memory-mapped).
    """
    from .prt.spec import TransferSpec
    from .prt.storage import load_transfer, precompute_to_folder

    out = Path(output)
    if out.suffix != ".prt":
        raise ValueError(f"output {output}: must be a folder named NAME.prt")
    glossy = type == "glossy"
    spec = TransferSpec(kind=type, order=order, shadowed=shadowed, bounces=bounces,
                        samples=samples, material=material or ("phong:20" if glossy else "lambert"),
                        albedo=albedo if albedo is not None else (0.2 if glossy else 0.8),
                        specular=specular, seed=seed)
    m = _mesh(mesh)
    if client is not None:
        from .distributed import attach
        from .distributed.prt import DaskBlockExecutor

        executor = DaskBlockExecutor(attach(client, _spec_of(device)))
        return load_transfer(precompute_to_folder(None, m, spec, out, executor=executor))
    with _runtime(device) as rt:
        path = precompute_to_folder(rt, m, spec, out)
    return load_transfer(path)


def _spec_of(device) -> Optional[str]:
    """The device spec workers open: a Runtime cannot travel, so it must be a string or None."""
    if device is None or isinstance(device, str):
        return device
    raise ValueError(f"device={device!r}: with client=, give a device spec string (each worker "
                     "opens its own device) or None")


def compress(prt, output: PathLike, n_clusters: int, n_components: int, *,
             init: str = "sortmeans++", classify: str = "sortcluster", max_iter: int = 100,
             tol: float = 1e-6, seed: int = 0, device=None, client=None):
    """LPCA of a ``NAME.prt`` (a path or the PRTData :func:`precompute` returned) into the
    folder ``output`` (``NAME.cpca``; resumable per iteration), as ``pyclrender compress``.

    ``client``: a ``distributed.Client``; classification and subspace updates run on its
    workers, which read the ``.prt``'s transfer from its path (it must be one they can see).

    Returns the loaded :class:`~pyclrender.prt.compressed.CompressedData`.
    """
    from .prt.compressed import compress_to_folder, load_compressed
    from .prt.storage import load_transfer

    out = Path(output)
    if out.suffix != ".cpca":
        raise ValueError(f"output {output}: must be a folder named NAME.cpca")
    data = prt if hasattr(prt, "transfer") else load_transfer(prt)
    if client is not None:
        from .distributed import attach
        from .distributed.lpca import DaskEngine

        cluster = attach(client, _spec_of(device), need_device=classify != "brute")
        engine = DaskEngine(cluster, Path(data.path) / "transfer.npy", len(data.transfer),
                            int(np.prod(data.transfer.shape[1:])))
        path = compress_to_folder(data, out, n_clusters, n_components, init=init,
                                  classify=classify, max_iter=max_iter, tol=tol, seed=seed,
                                  engine=engine)
    elif classify == "sortcluster":
        with _runtime(device) as rt:
            path = compress_to_folder(data, out, n_clusters, n_components, init=init,
                                      classify=classify, max_iter=max_iter, tol=tol, seed=seed,
                                      rt=rt)
    else:
        path = compress_to_folder(data, out, n_clusters, n_components, init=init,
                                  classify=classify, max_iter=max_iter, tol=tol, seed=seed)
    return load_compressed(path)


def relight(data, env="constant:1,1,1", *, rotate: float = 0.0, camera=None, width: int = 512,
            height: int = 512, fov: float = 40.0, device=None) -> dict:
    """Relight a transfer under an environment, as ``pyclrender relight``.

    Parameters
    ----------
    data : path or loaded data
        A ``NAME.prt`` or ``NAME.cpca`` folder, or what :func:`precompute` / :func:`compress`
        returned (a ``.cpca`` is relit from its compressed form).
    env : str or ndarray
        ``constant:R,G,B``, an ``.hdr`` / ``.exr`` lat-long map, or SH lighting of shape
        (L**2, 3).
    rotate : float
        Turn the environment about +y by this many degrees.
    camera : Camera, optional
        Default: the mesh framed from +z at ``width`` x ``height`` with ``fov``.

    Returns
    -------
    dict of (H, W, 3) float32: ``beauty``, ``surface``, ``alpha``.
    """
    from .prt.lighting import parse_environment
    from .relight.session import RelightSession, load_data
    from .scene.camera import framing_camera

    if isinstance(data, (str, os.PathLike)):
        data = load_data(data)
    order = data.spec.order
    if isinstance(env, np.ndarray):
        light = np.asarray(env, np.float64)
        if light.shape != (order * order, 3):
            raise ValueError(f"env: SH lighting must have shape ({order * order}, 3) for order "
                             f"{order}, got {light.shape}")
    else:
        light, _ = parse_environment(env, order)
    if camera is None:
        camera = framing_camera(data.mesh.vertices, fov, width, height)
    with _runtime(device) as rt:
        session = RelightSession(rt, data, camera)
        return session.frame(light, rotation_deg=rotate, rgba=False, linear=True).layers()
