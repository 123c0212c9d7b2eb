"""``NAME.dti/``: the precomputed transfer of an animation, a folder of ``meta.json`` and ``.npy``.

Every array is written atomically (temporary name, then rename), and ``meta.json`` records the
parameters and each stage as it completes, so an interrupted precompute resumes where it stopped
and, being deterministic, ends bit-identical to an uninterrupted one. The folder is complete when
``meta["complete"]`` is true. Files (F = frame number, zero-padded):

- ``gathers.npz``: tri, bary, weight (object space, the same in every frame)
- ``views_F.npy``: VIEW_DTYPE (H * W,) deep framebuffer of frame F
- ``explore_scores.npy``, ``wave1plan_F.npy``: the explore step's scores (frames x pixels in
  Morton order) and its first wave's rows; ``wave1_F.npz``: those rows' V until frame F's
  ``explored_F.npz`` is written
- ``plan_F.npy``, ``explored_F.npz``: rows (explored view samples, both waves), V (packed bits
  of their full rows)
- ``vmodel.npz``: the V subspaces (LPCA means and components) and the explored rows' labels
- ``sample_F.npy``: T rows of the run-time model's fitting sample (deleted once it is fitted)
- ``tbasis.npy``, ``tmodel.npz``: (C, K + 1, N) run-time T bases, mean first; the sample rows'
  features and labels (each row's candidate clusters)
- ``labels_F.npy``, ``coef_F.npy``, ``colour_F.npy``: run-time cluster, coefficients and rgb
  factor of each view sample; ``ridx_F.npy`` (uint16), ``rval_F.npy`` (P, m): each view
  sample's largest Haar coefficients of what the run-time model misses (:mod:`.haar`; absent in
  format version 1; float32 in version 2; from version 3 float16 over ``rscale_F.npy``, float32
  (P,), each row's scale: :meth:`DTIStore.residual` and :meth:`DTIStore.residual_half` read
  either); ``rows_F.npy`` (float32 (P, N), only with ``keep_rows``): the reconstructed T rows
  before run-time compression
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from ..imageio.atomic import atomic_path, write_json

FORMAT = "pyclrender-dti"
# 2: the run-time model's sparse Haar residual (ridx_F, rval_F); 3: its values in half floats
# with a scale a row (rscale_F)
VERSION = 3
READABLE = (1, 2, 3)


class DTIFileError(ValueError):
    """A NAME.dti folder is missing, incomplete, or made with other parameters."""


class DTIStore:
    """Read and write the files of one NAME.dti folder."""

    def __init__(self, path):
        self.path = Path(path)
        self.meta_path = self.path / "meta.json"
        self.meta = {}

    @classmethod
    def create_or_resume(cls, path, params: dict) -> "DTIStore":
        """Open ``path`` to (re)start a precompute with ``params``: a new folder, or one left by
        an interrupted run with the same parameters (anything else is refused)."""
        store = cls(path)
        if store.path.exists():
            if not store.meta_path.is_file():
                raise DTIFileError(f"{store.path}: exists but is not a NAME.dti folder "
                                   f"(no meta.json); remove it or choose another -o")
            store.meta = json.loads(store.meta_path.read_text())
            if store.meta.get("version") != VERSION:   # never finish one version's run with another
                raise DTIFileError(f"{store.path}: made by another version of pyclrender (format "
                                   f"version {store.meta.get('version')!r}, this one writes "
                                   f"{VERSION}); remove it or choose another -o")
            if store.meta.get("params") != params:
                old = store.meta.get("params", {})
                diff = sorted(k for k in set(old) | set(params) if old.get(k) != params.get(k))
                raise DTIFileError(f"{store.path}: exists with other parameters "
                                   f"({', '.join(diff)}); remove it or choose another -o")
            return store
        if not store.path.parent.is_dir():
            raise FileNotFoundError(f"output folder {store.path.parent} does not exist")
        store.path.mkdir()
        store.meta = {"format": FORMAT, "version": VERSION, "params": params, "stages": {},
                      "complete": False}
        store.flush()
        return store

    @classmethod
    def open(cls, path) -> "DTIStore":
        store = cls(path)
        if not store.meta_path.is_file():
            raise DTIFileError(f"{store.path}: not a NAME.dti folder (no meta.json)")
        try:
            store.meta = json.loads(store.meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise DTIFileError(f"{store.meta_path}: not valid JSON ({exc})") from None
        if store.meta.get("format") != FORMAT:
            raise DTIFileError(f"{store.meta_path}: format {store.meta.get('format')!r} is not "
                               f"{FORMAT!r}")
        if store.meta.get("version") not in READABLE:
            raise DTIFileError(f"{store.meta_path}: format version {store.meta.get('version')!r}; "
                               f"this pyclrender reads versions {', '.join(map(str, READABLE))}")
        if not store.meta.get("complete"):
            raise DTIFileError(f"{store.path}: incomplete (the precompute was interrupted; run it "
                               f"again with the same parameters to finish it)")
        return store

    def flush(self) -> None:
        write_json(self.meta_path, self.meta)

    def done(self, stage: str) -> bool:
        return bool(self.meta["stages"].get(stage))

    def mark(self, stage: str, info=True) -> None:
        self.meta["stages"][stage] = info
        self.flush()

    def file(self, name: str) -> Path:
        return self.path / name

    def has(self, name: str) -> bool:
        return self.file(name).is_file()

    def save(self, name: str, array: np.ndarray) -> None:
        with atomic_path(self.file(name)) as tmp:
            np.save(tmp, np.ascontiguousarray(array))

    def save_npz(self, name: str, **arrays) -> None:
        with atomic_path(self.file(name)) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)

    def load(self, name: str, mmap: bool = False) -> np.ndarray:
        p = self.file(name)
        if not p.is_file():
            raise DTIFileError(f"{self.path}: missing {name}")
        return np.load(p, mmap_mode="r" if mmap else None)

    def residual_half(self, t: int) -> tuple:
        """(ridx uint16 (P, m), rval float16 (P, m), rscale float32 (P,)) of frame ``t``'s sparse
        Haar residual as format 3 stores it (a version-2 file's float32 values quantized so, as
        version 3 would have written them: :func:`.haar.quantize`), for the run time's kernel."""
        from .haar import quantize

        ridx, rval = self.load(f"ridx_{t:05d}.npy"), self.load(f"rval_{t:05d}.npy")
        if self.meta.get("version", VERSION) >= 3:
            return ridx, np.asarray(rval, np.float16), \
                np.asarray(self.load(f"rscale_{t:05d}.npy"), np.float32)
        return (ridx, *quantize(rval))

    def residual(self, t: int) -> tuple:
        """(ridx uint16 (P, m), rval float32 (P, m)) of frame ``t``'s sparse Haar residual, in
        whichever format version wrote it (2: float32 values; 3: half floats and a row scale)."""
        from .haar import dequantize

        if self.meta.get("version", VERSION) >= 3:
            ridx, half, scale = self.residual_half(t)
            return ridx, dequantize(half, scale)
        return self.load(f"ridx_{t:05d}.npy"), \
            np.asarray(self.load(f"rval_{t:05d}.npy"), np.float32)

    def load_npz(self, name: str) -> dict:
        p = self.file(name)
        if not p.is_file():
            raise DTIFileError(f"{self.path}: missing {name}")
        with np.load(p) as z:
            return {k: z[k] for k in z.files}

    def size_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.path.iterdir() if p.is_file())


def check_space(folder: Path, need_bytes: int, need_memory: int) -> None:
    """Refuse before starting when the disk under ``folder`` or the memory is short."""
    free = shutil.disk_usage(folder).free
    if need_bytes > free:
        raise DTIFileError(f"{folder}: the precompute needs about {need_bytes / 2**20:.0f} MiB "
                           f"of disk, {free / 2**20:.0f} MiB are free")
    try:
        import os
        avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if need_memory > avail:
        raise DTIFileError(f"the precompute needs about {need_memory / 2**20:.0f} MiB of memory, "
                           f"{avail / 2**20:.0f} MiB are available; use fewer gathers, a smaller "
                           f"--explore or a lower resolution")
