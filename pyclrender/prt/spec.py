"""What a PRT precomputation computes: transfer type, SH order, material, sampling, seed.

"Order L" follows the PRT literature (Sloan et al. 2002): L bands, l = 0 .. L - 1, so L**2
coefficients a vector (order 5 = 25, order 8 = 64; ``lmax = L - 1`` in :mod:`pyclrender.core.sh`).
A diffuse transfer vector holds L**2 numbers a vertex, a glossy transfer matrix L**2 x L**2.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..core.sh import lmax_from_n_bands

KINDS = ("diffuse", "glossy")
MAX_ORDER = 8  # private accumulators of kernels/prt_transfer.cl are sized for up to 64 coefficients
MAX_BOUNCES = 8


def parse_material(text: str) -> dict:
    """``lambert``, ``phong:EXPONENT`` or ``ward:ALPHA`` -> {"kind": ..., "param": float}."""
    kind, _, value = str(text).strip().lower().partition(":")
    if kind == "lambert" and not value:
        return {"kind": "lambert", "param": 0.0}
    if kind in ("phong", "ward") and value:
        try:
            param = float(value)
        except ValueError:
            param = float("nan")
        if kind == "phong" and not (math.isfinite(param) and 1.0 <= param <= 10000.0):
            raise ValueError(f"material {text!r}: the Phong exponent must be in [1, 10000]")
        if kind == "ward" and not (math.isfinite(param) and 0.0 < param <= 1.0):
            raise ValueError(f"material {text!r}: the Ward alpha must be in (0, 1]")
        return {"kind": kind, "param": param}
    raise ValueError(f"material {text!r}: expected lambert, phong:EXPONENT or ward:ALPHA")


def strata(samples: int) -> tuple:
    """(n_z, n_phi) with n_z * n_phi close to ``samples`` and strata about square in solid angle
    (z spans 2, phi spans 2 pi, so n_phi ~ pi n_z)."""
    n_z = max(1, round(math.sqrt(samples / math.pi)))
    return n_z, max(1, round(samples / n_z))


@dataclass(frozen=True)
class TransferSpec:
    """Parameters of a precomputation (validated on construction).

    Parameters
    ----------
    kind : {"diffuse", "glossy"}
    order : int, default=5
        SH order L (L bands, L**2 coefficients), 1..8.
    shadowed : bool, default=True
        Visibility by ray casting; False gives unshadowed diffuse transfer (cosine only).
    bounces : int, default=0
        Interreflection bounces (diffuse: gathered from the previous bounce's vertex values).
    samples : int, default=1024
        Directions a vertex a pass (rounded to n_z * n_phi strata; see :attr:`n_dirs`).
    material : str
        ``lambert`` for diffuse; ``phong:N`` or ``ward:ALPHA`` for glossy (applied at relighting).
    albedo : float, default=0.8
        Diffuse albedo (glossy: the diffuse part kd, which is also what interreflects).
    specular : float, default=0.5
        Glossy lobe weight ks (glossy only).
    seed : int, default=0
    offset : float, default=1e-4
        Ray origins are moved this fraction of the mesh's bounding-box diagonal along the normal.
    """

    kind: str = "diffuse"
    order: int = 5
    shadowed: bool = True
    bounces: int = 0
    samples: int = 1024
    material: str = "lambert"
    albedo: float = 0.8
    specular: float = 0.5
    seed: int = 0
    offset: float = 1e-4

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if isinstance(self.order, bool) or not isinstance(self.order, int) or \
                not 1 <= self.order <= MAX_ORDER:
            raise ValueError(f"order must be an integer in 1..{MAX_ORDER} (SH bands), "
                             f"got {self.order!r}")
        if isinstance(self.bounces, bool) or not isinstance(self.bounces, int) or \
                not 0 <= self.bounces <= MAX_BOUNCES:
            raise ValueError(f"bounces must be an integer in 0..{MAX_BOUNCES}, "
                             f"got {self.bounces!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or \
                not 1 <= self.samples <= 1 << 20:
            raise ValueError(f"samples must be an integer in 1..{1 << 20}, got {self.samples!r}")
        mat = parse_material(self.material)
        if self.kind == "diffuse" and mat["kind"] != "lambert":
            raise ValueError(f"material {self.material!r}: diffuse transfer takes lambert; "
                             "use --type glossy for phong/ward")
        if self.kind == "glossy" and mat["kind"] == "lambert":
            raise ValueError("material 'lambert': glossy transfer needs phong:N or ward:ALPHA")
        if self.kind == "glossy" and not self.shadowed:
            raise ValueError("glossy transfer is always shadowed (shadowed=False is diffuse only)")
        if not self.shadowed and self.bounces:
            raise ValueError("bounces need shadowed transfer (interreflection comes from hits)")
        for name in ("albedo", "specular"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
        if not 0 <= int(self.seed) < 2 ** 64:
            raise ValueError(f"seed must be in [0, 2**64), got {self.seed!r}")
        if not (isinstance(self.offset, float) and 0.0 < self.offset < 0.1):
            raise ValueError(f"offset must be a float in (0, 0.1), got {self.offset!r}")

    @property
    def lmax(self) -> int:
        return lmax_from_n_bands(self.order)

    @property
    def n_coeffs(self) -> int:
        return self.order * self.order

    @property
    def strata(self) -> tuple:
        return strata(self.samples)

    @property
    def n_dirs(self) -> int:
        n_z, n_phi = self.strata
        return n_z * n_phi

    @property
    def result_shape_per_vertex(self) -> tuple:
        nc = self.n_coeffs
        return (nc,) if self.kind == "diffuse" else (nc, nc)

    def to_meta(self) -> dict:
        d = asdict(self)
        d["seed"] = int(self.seed)
        d["n_dirs"] = self.n_dirs
        d["strata"] = list(self.strata)
        return d

    @classmethod
    def from_meta(cls, meta: dict) -> "TransferSpec":
        fields = ("kind", "order", "shadowed", "bounces", "samples", "material", "albedo",
                  "specular", "seed", "offset")
        return cls(**{k: meta[k] for k in fields})
