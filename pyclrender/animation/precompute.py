"""The adaptive precompute of the direct-to-indirect transfer over an animation (the thesis's three
steps), into a resumable ``NAME.dti`` folder.

1. **Explore** (:mod:`.explore`): full rows (every gather) for a sparse, adaptive set of view
   samples over all frames, in two waves: the first by a score (discontinuities, moving objects,
   keyframes), the second (``explore_adaptive`` of the budget) where the first wave's rows are
   least like the interpolation of their neighbours.
2. **Subspaces**: :class:`pyclrender.compression.LPCA` on the explored rows of the visibility
   V = T / G (G, the exact geometric factor, is cheap for every entry; only V costs rays, and V is
   far smoother than T, whose near-field 1/r^2 spikes a subspace fits poorly).
3. **Reconstruct**: every other row starts from an inverse-distance interpolation of its 4 nearest
   explored rows in (position, normal, frame), takes the cluster of the nearest, and is corrected
   in that cluster's subspace from a few leverage-chosen entries (:mod:`.reconstruct`); held-out
   entries check it, and rows whose check fails are computed in full. Blocks of rows are done
   on the device, from G to the run-time coefficients (:mod:`.rows_device`).

For the run time, T = G V of every row is compressed again per cluster: an LPCA fit on a seeded
sample of reconstructed T rows (reconstructed first, alone: a row's result depends on nothing
but itself), classified in a sketch of their span (:mod:`.runtime_fit`), then one pass reconstructs every row and projects it on the best of its
nearest sample rows' clusters, keeping what that cluster's subspace misses as the row's largest
coefficients in a Haar basis over the gathers (:mod:`.haar`). A relit frame is then a
projection of the gathers' light once per cluster, one Haar transform of it, and a short dense
and a short sparse dot product per view sample. Work is done in independent blocks (one
frame, a block of rows), the unit a scale-out can farm out; everything is seeded, so a resumed
run is bit-identical.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Callable, Optional

import numpy as np

from ..compression import LPCA
from ..device import Runtime
from .entries import FrameBuffers, row_colour
from .haar import MAX_GATHERS, default_coefficients, quantize
from .reconstruct import leverage
from .rows_device import RowKernels, read
from .runtime_fit import fit_runtime_bases
from .explore import (choose_explored, explore_rows, explore_scores, idw_weights, morton2,
                      row_features, second_wave)
from .samples import GATHER_SAMPLER, Gathers, gather_frame, gather_samples, view_samples
from .storage import DTIStore, check_space

BLOCK_ENTRIES = 1 << 22   # entries of the rows reconstructed together (two float32 buffers)


@dataclass
class Settings:
    """What the user chooses; :func:`derived` turns the quality parameter into the rest."""

    frames: list
    width: int
    height: int
    gathers: int = 1024
    explore: float = 0.02          # fraction of view samples (over all frames) explored in full
    target_error: float = 0.3      # held-out G-weighted rms visibility error that sends a row
    seed: int = 0                  # to full exploration
    keep_rows: bool = False        # also store reconstructed T rows (small scenes, tests)
    tuning: dict = field(default_factory=dict)   # overrides of derived() (experiments, tests)

    def check(self) -> None:
        if not self.frames:
            raise ValueError("no frames to precompute")
        if not 0 < self.explore <= 1:
            raise ValueError(f"explore must be in (0, 1], got {self.explore}")
        if not self.target_error > 0:
            raise ValueError(f"target_error must be > 0, got {self.target_error}")
        if not 16 <= self.gathers <= MAX_GATHERS:
            raise ValueError(f"gathers must be in [16, {MAX_GATHERS}], got {self.gathers}")


def derived(settings: Settings, n_explored: int) -> dict:
    """Subspace sizes and entry counts that follow from the quality parameter."""
    # V subspaces: 12 components (36 entries a row) from 4,096 gathers on (cornell-animated
    # 128 x 72, 4,096 gathers, 8 frames, 3.26 % of the entries traced either way: reconstructed
    # rows 3.15 % from the dense tensor against 3.51 % with 8 components and 24 entries)
    k = int(min(8 if settings.gathers < 4096 else 12, max(2, settings.gathers // 16)))
    # up to 128 clusters fitted on up to 12,000 explored rows (cornell-animated 320 x 180, 4,096
    # gathers, 24 frames, explore 4 %: relit error against the dense tensor 2.52 % with 64 on
    # 6,000, 2.43 % with 128 on 12,000, the subspaces' stage 36 -> 79 s)
    clusters = int(min(128, max(1, n_explored // (8 * (k + 1)))))
    n_rows = settings.width * settings.height * len(settings.frames)
    # the run-time model: more rows a cluster beat more clusters until the sample is large
    # (cornell-animated 128 x 72, 1,024 gathers, 8 frames, relit error against the dense tensor:
    # 12,000 rows x 120 clusters x 16 components 7.3 %; 48,000 x 120 x 16 4.6 %; 48,000 x 240 x
    # 16 3.7 %; 48,000 x 120 x 24 3.7 %; the reconstructed rows alone 3.4 %. 320 x 180, 4,096
    # gathers, 4 frames, 48,000 rows: 240 x 16 5.5 %, 360 x 16 5.1 %, 240 x 24 4.5 %; 120 x 16
    # 7.5 %): see runtime_fit
    fit_rows = int(min(n_rows, 48000))
    return {"v_components": k, "clusters": clusters, "entries_per_row": 3 * k,
            "v_fit_rows": 12000,          # explored rows the V subspaces are fitted on
            "heldout_per_row": 16, "ridge": 0.03,
            # rows that pass the check are fitted again to their held-out entries too
            "heldout_refit": True, "pixel_offsets": True,
            # the explore budget's share placed in a second wave, by the first wave's variation
            "explore_adaptive": 0.5, "t_components": int(min(24, 3 * k)),
            "t_clusters": int(min(240, max(1, fit_rows // 100))), "fit_rows": fit_rows,
            "t_sketch": 256, "t_iterations": 4,
            # what the run-time model misses, a row's largest Haar coefficients (:mod:`.haar`)
            "t_residual": default_coefficients(settings.gathers),
            "neighbours": 4, "leverage_mix": 0.5,
            # each row's run-time cluster: the best of its nearest sample rows' clusters
            # (cornell-animated 128x72, 1,024 gathers, 8 frames: relit error against the dense
            # tensor 9.9 % with 2, 8.4 % with 8, 7.8 % with 16, 7.3 % with 32, for the same time)
            "t_candidates": 32,
            # measured on reconstructed T rows: random seeds and 8 rounds fit within 1 % of
            # SortMeans++ and 15 rounds at a third of the time; brute classification was faster
            # than SortCluster's bounds at these sizes (labels are identical either way), and than
            # "brute-device" on 2-core PoCL (16.7 s against 13 s at 320x180, 256 gathers)
            "lpca_init": "random", "lpca_iterations": 8, "lpca_classify": "brute",
            **settings.tuning}


@dataclass
class Stats:
    rays: int = 0
    dense_rays: int = 0
    explored_rows: int = 0
    reconstructed_rows: int = 0
    fallback_rows: int = 0
    seconds: dict = field(default_factory=dict)


def _tick(stats: Stats, stage: str, t0: float) -> float:
    now = time.perf_counter()
    stats.seconds[stage] = stats.seconds.get(stage, 0.0) + now - t0
    return now


def estimate_bytes(settings: Settings, n_explored: int, t_components: int, clusters: int,
                   t_residual: int = 0) -> tuple:
    """(disk, memory) bytes the precompute will need, roughly."""
    P, N, F = settings.width * settings.height, settings.gathers, len(settings.frames)
    per_frame = P * (52 + 4 + 4 * t_components + 12 + 4 + 4 * t_residual) + \
        (P * N * 4 if settings.keep_rows else 0)
    sample = min(P * F, 48000) * N * 4                 # the run-time model's fitting rows
    disk = F * per_frame + n_explored * (N // 8 + 8) + clusters * (t_components + 10) * N * 4 \
        + sample
    memory = n_explored * N * 9 + 4 * BLOCK_ENTRIES * 4 + 3 * sample
    return int(disk * 1.2), int(memory * 1.5)


def precompute_animation(rt: Runtime, scene, out, settings: Settings,
                         progress: Optional[Callable[[str, float], None]] = None,
                         source: str = "", executor=None) -> DTIStore:
    """Run (or resume) the precompute of ``scene`` (animated, at ``settings`` resolution) into
    ``out`` (a NAME.dti folder). ``progress(stage, fraction)`` is called as work completes.

    ``executor``: computes the explored full rows elsewhere (e.g.
    :class:`pyclrender.distributed.dti.DaskTensorExecutor`): ``executor.explore(scene, gathers,
    views, plan, frames)`` yields ``(t, V, rays)`` for each of ``frames`` in any order, with the
    same values as :func:`.explore.explore_rows` on that frame's :class:`FrameBuffers`."""
    from scipy.spatial import cKDTree

    settings.check()
    scene = scene.with_resolution(settings.width, settings.height)
    anim = scene.animation
    for t in settings.frames:
        if anim is None:
            if t != 0:
                raise ValueError(f"scene {scene.name!r} is not animated: only frame 0 exists")
        else:
            anim.check_frame(t)
    params = {**asdict(settings), "scene": scene.name, "source": source,
              "scene_digest": scene_digest(scene), "gather_sampler": GATHER_SAMPLER}
    say = progress or (lambda stage, frac: None)
    store = DTIStore.create_or_resume(out, params)
    stats = Stats(**store.meta.get("stats", {})) if store.meta.get("stats") else Stats()
    F, P, N = len(settings.frames), settings.width * settings.height, settings.gathers
    t0 = time.perf_counter()

    # ---- samples
    if not store.done("gathers"):
        g = gather_samples(scene, N, settings.seed)
        store.save_npz("gathers.npz", tri=g.tri, bary=g.bary, weight=g.weight, key=g.key)
        store.mark("gathers")
    gz = store.load_npz("gathers.npz")
    gathers = Gathers(gz["tri"], gz["bary"], gz["weight"], gz["key"])
    frames = {t: scene.at_frame(t) for t in settings.frames}
    # Frames whose geometry and camera equal an earlier frame's (a held pose) are aliases of it:
    # computed once, so identical frames relight identically (no flicker from sampling).
    uframes, aliases, seen = [], {}, {}
    for t in settings.frames:
        key = _frame_digest(frames[t])
        if key in seen:
            aliases[str(t)] = seen[key]
        else:
            seen[key] = t
            uframes.append(t)
    store.meta["aliases"] = aliases
    UF = len(uframes)
    for i, t in enumerate(uframes):
        if not store.has(f"views_{t:05d}.npy"):
            store.save(f"views_{t:05d}.npy", view_samples(rt, frames[t]))
        say("view samples", (i + 1) / UF)
    views = {t: store.load(f"views_{t:05d}.npy") for t in uframes}
    t0 = _tick(stats, "samples", t0)

    lo, hi = scene.bounds()
    diag = float(np.linalg.norm(np.asarray(hi, np.float64) - lo))
    cam = scene.camera
    pixel = 2 * math.tan(math.radians(cam.fov) / 2) * float(
        np.linalg.norm(np.subtract(cam.eye, cam.target))) / cam.height / diag

    # ---- 1. explore, in two waves: the first by the scores alone, the second where the first
    # wave's rows are least like the interpolation of their neighbours
    moving = set()
    if anim is not None:
        moving = {i for i, s in enumerate(scene.shapes) if s.name in anim.shapes}
    key_step = max(1, UF // 4)
    adaptive = float(derived(settings, 0)["explore_adaptive"])
    order = np.argsort(morton2(settings.width, settings.height), kind="stable")
    if not store.done("explore_wave1"):
        scores = []
        for i, t in enumerate(uframes):
            s = explore_scores(views[t], settings.width, settings.height, moving)
            if i % key_step == 0 or i == UF - 1:
                s = 2.0 * s                                   # keyframes
            scores.append(s[order])
        scores = np.concatenate(scores)
        n_valid = int(np.count_nonzero(scores))
        budget = int(math.ceil(settings.explore * n_valid))
        budget = max(budget, min(n_valid, 16 * UF))
        first = max(min(budget, 16 * UF), int(math.ceil((1 - adaptive) * budget)))
        offset = float(np.random.default_rng([settings.seed, 17]).uniform())
        picked = choose_explored(scores, first, offset)
        frame_of, pix = np.divmod(picked, P)
        for i, t in enumerate(uframes):
            store.save(f"wave1plan_{t:05d}.npy",
                       np.sort(order[pix[frame_of == i]]).astype(np.int32))
        store.save("explore_scores.npy", scores.astype(np.float32))
        store.meta["n_valid_rows"], store.meta["explore_budget"] = n_valid, budget
        store.mark("explore_wave1")

    buffers, bvhs = {}, {}

    def fb(t):                  # one frame on the device, made when first needed; its host BVH
        if t not in buffers:    # kept for the later passes over the frames
            buffers.clear()
            buffers[t] = FrameBuffers(rt, frames[t], views[t],
                                      {**gather_frame(frames[t], scene, gathers)},
                                      bvh=bvhs.get(t))
            bvhs[t] = buffers[t].host_bvh
        return buffers[t]

    def trace(plan_of: dict, todo: list):          # (t, V, rays) of each frame in todo
        if executor is not None and todo:    # blocks of frames x rows elsewhere, any order
            return executor.explore(scene, gathers, views, plan_of, todo)
        return ((t, *explore_rows(fb(t), plan_of[t])) for t in todo)

    final = [t for t in uframes if store.has(f"explored_{t:05d}.npz")]
    if not store.done("explore_plan"):
        wave1 = {t: store.load(f"wave1plan_{t:05d}.npy") for t in uframes}
        todo = [t for t in uframes if not store.has(f"wave1_{t:05d}.npz")]
        for i, (t, V, rays) in enumerate(trace(wave1, todo),
                                         start=UF - len(todo)):
            store.save_npz(f"wave1_{t:05d}.npz", rows=wave1[t],
                           V=np.packbits(V.astype(bool), axis=1), rays=np.int64(rays))
            say("explore", (i + 1) / UF * (1 - adaptive))
        plan = second_wave(store, uframes, views, wave1, order, diag, pixel,
                            store.meta["explore_budget"], settings.seed, N)
        for t in uframes:
            store.save(f"plan_{t:05d}.npy", plan[t])
        store.mark("explore_plan")
    plan = {t: store.load(f"plan_{t:05d}.npy") for t in uframes}
    n_explored = int(sum(len(p) for p in plan.values()))
    d = derived(settings, n_explored)
    disk, memory = estimate_bytes(settings, n_explored, d["t_components"], d["clusters"],
                                  d["t_residual"])
    check_space(store.path, disk, memory)
    store.meta["derived"] = d
    store.flush()

    # the second wave's rows, traced and merged with the first's in each frame's plan order
    todo = [t for t in uframes if t not in final]
    w1 = {t: store.load_npz(f"wave1_{t:05d}.npz") for t in todo}
    wave2 = {t: np.setdiff1d(plan[t], w1[t]["rows"]).astype(np.int32) for t in todo}
    for i, (t, V2, rays2) in enumerate(trace(wave2, todo), start=UF - len(todo)):
        rows = np.concatenate([w1[t]["rows"], wave2[t]])
        V = np.concatenate([np.unpackbits(w1[t]["V"], axis=1, count=N), V2.astype(np.uint8)])
        at = np.argsort(rows, kind="stable")
        assert np.array_equal(rows[at], plan[t])
        store.save_npz(f"explored_{t:05d}.npz", rows=plan[t],
                       V=np.packbits(V[at].astype(bool), axis=1),
                       rays=np.int64(int(w1[t]["rays"]) + int(rays2)))
        store.file(f"wave1_{t:05d}.npz").unlink(missing_ok=True)
        say("explore", (1 - adaptive) + adaptive * (i + 1) / UF)
    explored_V, explored_feat, frame_rays = [], [], []
    for t in uframes:
        z = store.load_npz(f"explored_{t:05d}.npz")
        explored_V.append(np.unpackbits(z["V"], axis=1, count=N))
        explored_feat.append(row_features(views[t][z["rows"]], t, diag, pixel))
        frame_rays.append(int(z["rays"]))
    explored_rays = sum(frame_rays)
    explored_V = np.concatenate(explored_V)
    explored_feat = np.concatenate(explored_feat)
    t0 = _tick(stats, "explore", t0)

    # ---- 2. subspaces of V
    if not store.done("vmodel"):
        k, C = d["v_components"], d["clusters"]
        rng = np.random.default_rng([settings.seed, 23])
        fit_rows_idx = np.sort(rng.permutation(n_explored)[:min(n_explored, d["v_fit_rows"])])
        X = explored_V[fit_rows_idx].astype(np.float64)
        model = LPCA(n_clusters=min(C, len(X)), n_components=min(k, N - 1),
                     max_iter=d["lpca_iterations"], init=d["lpca_init"],
                     classify=d["lpca_classify"], device=rt, random_state=settings.seed).fit(X)
        labels = model.predict(explored_V.astype(np.float64))
        store.save_npz("vmodel.npz", means=model.means_.astype(np.float32),
                       components=model.components_.astype(np.float32),
                       labels=labels.astype(np.int32))
        store.mark("vmodel", {"lpca_iterations": int(model.n_iter_),
                              "objective": model.objective_["phi_var"]})
        say("subspaces", 1.0)
    vm = store.load_npz("vmodel.npz")
    v_labels, v_comps = vm["labels"], vm["components"]          # float32: the big gathers
    lev = leverage(v_comps)
    C = len(v_comps)
    t0 = _tick(stats, "subspaces", t0)

    # ---- 3. reconstruct every other row
    tree = cKDTree(explored_feat)
    rk = RowKernels(rt, explored_V, v_comps, lev)
    ctx = _Context(views=views, plan=plan, explored_V=explored_V, v_labels=v_labels,
                   tree=tree, diag=diag, pixel=pixel, d=d, settings=settings,
                   offsets=np.cumsum([0] + [len(plan[t]) for t in uframes]),
                   explored_rays=frame_rays, rk=rk)
    sample = _fit_sample(settings.seed, uframes, views, d["fit_rows"])
    # the run-time model's fitting rows first (reconstructed as they will be in the full pass:
    # their entries are traced twice, counted once)
    for i, t in enumerate(uframes):
        if not store.done("tmodel") and not store.has(f"sample_{t:05d}.npy"):
            info, T = _reconstruct_frame(fb(t), t, i, ctx, only=sample[t])
            store.save(f"sample_{t:05d}.npy", T)
            store.meta.setdefault("sample_rays", {})[str(t)] = info["rays"]
            store.flush()
        say("run-time sample", (i + 1) / UF)
    t0 = _tick(stats, "sample rows", t0)

    # ---- run-time compression: LPCA on the sample's T rows; then the full pass: every row
    # reconstructed and given its cluster (the best of its nearest sample rows' clusters)
    # and coefficients
    kt, Ct = d["t_components"], d["t_clusters"]
    if not store.done("tmodel"):
        X = np.concatenate([store.load(f"sample_{t:05d}.npy") for t in uframes])
        feats = [row_features(views[t][sample[t]], t, diag, pixel) for t in uframes]
        tbasis, t_lab, info = fit_runtime_bases(X, Ct, kt, iterations=d["t_iterations"],
                                                sketch_dim=d["t_sketch"], seed=settings.seed)
        store.save("tbasis.npy", tbasis)
        store.save_npz("tmodel.npz", features=np.concatenate(feats).astype(np.float32),
                       labels=t_lab)
        store.mark("tmodel", info)
        say("run-time subspaces", 1.0)
        del X
        for t in uframes:                # fitted: the sample rows are not needed again
            store.file(f"sample_{t:05d}.npy").unlink(missing_ok=True)
    t0 = _tick(stats, "run-time subspaces", t0)
    tbasis = store.load("tbasis.npy")                             # float32
    tm = store.load_npz("tmodel.npz")
    ttree, t_labels = cKDTree(tm["features"]), tm["labels"]
    rk.set_tbasis(tbasis)
    for i, t in enumerate(uframes):
        if str(t) not in store.meta.get("frames", {}):    # else done before an interruption
            info, _ = _reconstruct_frame(fb(t), t, i, ctx, store=store,
                                         runtime=(ttree, t_labels))
            store.save(f"colour_{t:05d}.npy", row_colour(frames[t].materials, views[t]))
            store.meta.setdefault("frames", {})[str(t)] = info
            store.flush()
        say("reconstruct", (i + 1) / UF)
    t0 = _tick(stats, "reconstruct", t0)

    fr = store.meta["frames"]
    C = len(tbasis)
    stats.explored_rows = n_explored
    stats.reconstructed_rows = sum(v["reconstructed"] for v in fr.values())
    stats.fallback_rows = sum(v["fallback"] for v in fr.values())
    stats.rays = explored_rays + sum(v["rays"] for v in fr.values())
    stats.dense_rays = sum(v["dense_rays"] for v in fr.values())
    total = F * P * N
    store.meta["stats"] = asdict(stats)
    store.meta["summary"] = {
        "frames": F, "width": settings.width, "height": settings.height, "gathers": N,
        "valid_rows": store.meta["n_valid_rows"],
        "explored_fraction": n_explored / max(store.meta["n_valid_rows"], 1),
        "computed_fraction": stats.rays / total,
        "rays_over_dense": stats.rays / max(stats.dense_rays, 1),
        "fallback_fraction": stats.fallback_rows / max(stats.reconstructed_rows, 1),
        "clusters": C, "components": kt, "rays": stats.rays,
        # the fitting sample's entries, traced again in the full pass (counted once above)
        "rays_repeated": int(sum(store.meta.get("sample_rays", {}).values())),
        "precompute_s": sum(stats.seconds.values())}
    store.meta["complete"] = True
    store.flush()
    store.meta["summary"]["storage_mb"] = store.size_bytes() / 2 ** 20
    store.flush()
    return store


@dataclass
class _Context:
    views: dict
    plan: dict
    explored_V: np.ndarray
    v_labels: np.ndarray
    tree: object
    diag: float
    pixel: float
    d: dict
    settings: Settings
    offsets: np.ndarray
    explored_rays: list          # per unique frame: live entries of its explored rows
    rk: RowKernels


def scene_digest(scene) -> str:
    """SHA-256 of the rest pose's geometry and materials: a NAME.dti is only valid for it."""
    import hashlib

    h = hashlib.sha256(np.ascontiguousarray(scene.vertices).tobytes())
    h.update(np.ascontiguousarray(scene.triangles).tobytes())
    h.update(np.ascontiguousarray(scene.triangle_material).tobytes())
    h.update(scene.material_records().tobytes())
    return h.hexdigest()


def _frame_digest(frame_scene) -> str:
    import hashlib

    from ..scene.camera import camera_vectors
    h = hashlib.sha256(np.ascontiguousarray(frame_scene.vertices).tobytes())
    h.update(camera_vectors(frame_scene.camera).tobytes())
    return h.hexdigest()


def _fit_sample(seed: int, uframes: list, views: dict, n: int) -> dict:
    """Rows (per frame, sorted) the run-time LPCA is fitted on: a seeded uniform sample of the
    valid view samples of all frames."""
    valid = [np.flatnonzero(views[t]["material"] >= 0) for t in uframes]
    total = sum(len(v) for v in valid)
    rng = np.random.default_rng([seed, 41])
    pick = np.sort(rng.permutation(total)[:min(n, total)])
    bounds = np.cumsum([0] + [len(v) for v in valid])
    return {t: valid[i][pick[(pick >= bounds[i]) & (pick < bounds[i + 1])] - bounds[i]]
            for i, t in enumerate(uframes)}


def _reconstruct_frame(fbuf: FrameBuffers, t, i, ctx: _Context, only: Optional[np.ndarray] = None,
                       store: Optional[DTIStore] = None, runtime=None) -> tuple:
    """One frame's rows, block by block on the device (:class:`.rows_device.RowKernels`): the
    entries each row needs are traced, the row fitted and checked (rows failing the check traced
    in full). ``only`` (sorted row indices): just those rows, returning (info, their T rows) -
    the run-time model's fitting sample, before that model exists. Else every row, with
    ``runtime`` = (tree, labels) of the run-time model: writes the frame's run-time labels and
    coefficients (and the T rows with keep_rows) to ``store`` and returns (info, None).
    A row's result depends on nothing but itself (its offsets are drawn per row from one stream
    a frame), so a row reconstructed in both calls comes out the same in both."""
    settings, d, rk = ctx.settings, ctx.d, ctx.rk
    views = ctx.views[t]
    P, N = len(views), settings.gathers
    s, h, nb = d["entries_per_row"], d["heldout_per_row"], d["neighbours"]
    S = s + h
    explored_rows = ctx.plan[t]
    mine = slice(ctx.offsets[i], ctx.offsets[i + 1])
    valid = views["material"] >= 0
    is_explored = np.zeros(P, bool)
    is_explored[explored_rows] = True
    todo = np.flatnonzero(valid & ~is_explored)
    if d["pixel_offsets"]:
        # a pixel's sampling offsets are the same in every frame, so where the frames see much
        # the same (a slow camera), a pixel's entries and its error change little between
        # frames: less flicker
        rng = np.random.default_rng([settings.seed, 31])
        off1, off2 = rng.uniform(size=P)[todo], rng.uniform(size=P)[todo]
    else:
        rng = np.random.default_rng([settings.seed, 31, int(t)])
        off1, off2 = rng.uniform(size=len(todo)), rng.uniform(size=len(todo))
    exp_at = np.arange(len(explored_rows))
    if only is not None:
        keep_e, keep_t = np.isin(explored_rows, only), np.isin(todo, only)
        explored_rows, exp_at = explored_rows[keep_e], exp_at[keep_e]
        todo, off1, off2 = todo[keep_t], off1[keep_t], off2[keep_t]
    feats = row_features(views, t, ctx.diag, ctx.pixel)
    rays, fallback = 0, 0
    dense_rays = ctx.explored_rays[i] if only is None else 0
    n_todo = len(todo)
    want_mask = np.zeros(P, bool)
    if only is not None:
        want_mask[only] = True
    out_T = np.zeros((int(want_mask.sum()), N), np.float32)
    where = np.cumsum(want_mask) - 1
    if runtime is not None:
        ttree, t_labels = runtime
        labels = np.full(P, -1, np.int32)
        coef = np.zeros((P, rk.K), np.float32)
        n_res = int(d["t_residual"])
        ridx, rval = np.zeros((P, n_res), np.uint16), np.zeros((P, n_res), np.float32)
        keep = np.zeros((P, N), np.float32) if settings.keep_rows else None
    block = max(64, BLOCK_ENTRIES // N)

    def emit(rows, d_g, d_x):           # what the host needs of a block's rows T = G x
        sel = np.flatnonzero(want_mask[rows])
        if len(sel):
            out_T[where[rows[sel]]] = rk.take(d_g, d_x, sel)
        if runtime is None:
            return
        nc = int(min(d["t_candidates"], len(t_labels)))
        _, cand = ttree.query(row_features(views[rows], t, ctx.diag, ctx.pixel), k=nc)
        cand = t_labels[np.asarray(cand).reshape(len(rows), -1)]
        labels[rows], coef[rows] = rk.project(d_g, d_x, cand)
        if n_res:
            ridx[rows], rval[rows] = rk.residual(d_g, d_x, labels[rows], coef[rows], n_res)
        if keep is not None:
            keep[rows] = rk.take(d_g, d_x, np.arange(len(rows)))

    for b0 in range(0, len(explored_rows), block):                  # explored rows: exact
        rows = explored_rows[b0:b0 + block]
        d_rows, d_g = fbuf.rows_g_device(rows)
        d_x = rk.rows_buffer(len(rows))
        rk.put(d_x, np.arange(len(rows)), ctx.explored_V[mine][exp_at[b0:b0 + len(rows)]])
        emit(rows, d_g, d_x)
    k_nb = min(nb, len(ctx.explored_V))
    for b0 in range(0, n_todo, block):
        rows = todo[b0:b0 + block]
        blk = slice(b0, b0 + len(rows))
        B = len(rows)
        d_rows, d_g = fbuf.rows_g_device(rows)
        dist, idx = ctx.tree.query(feats[rows], k=k_nb)
        dist, idx = dist.reshape(B, -1), idx.reshape(B, -1)
        w = idw_weights(dist)
        lab = ctx.v_labels[idx[:, 0]]
        ch = rk.choose(d_g, lab, off1[blk], off2[blk], s, h, d["leverage_mix"])
        live = read(rk.rt, ch["live"], B, np.int32)
        dense_rays += int(live.sum())
        d_v = fbuf.chosen_device(d_rows, B, S, ch["cols"], ch["use"])
        rays += int(read(rk.rt, ch["use"], (B, S), np.uint8).sum())
        d_x, err = rk.fit(d_g, idx, w, ch, d_v, B, s, h, d["ridge"] / N, d["heldout_refit"])
        bad = err > settings.target_error
        if bad.any():
            _, Vf = fbuf.rows(rows[bad])
            rays += int(live[bad].sum())
            rk.put(d_x, np.flatnonzero(bad), Vf)
            fallback += int(bad.sum())
        emit(rows, d_g, d_x)
    info = {"explored": int(len(explored_rows)), "reconstructed": int(n_todo),
            "fallback": fallback, "rays": rays, "dense_rays": dense_rays}
    if runtime is not None:
        store.save(f"coef_{t:05d}.npy", coef)
        store.save(f"ridx_{t:05d}.npy", ridx)
        half, scale = quantize(rval)
        store.save(f"rval_{t:05d}.npy", half)
        store.save(f"rscale_{t:05d}.npy", scale)
        if keep is not None:
            store.save(f"rows_{t:05d}.npy", keep)
        store.save(f"labels_{t:05d}.npy", labels)
        return info, None
    return info, out_T
