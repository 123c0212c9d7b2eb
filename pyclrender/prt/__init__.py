"""Precomputed radiance transfer (Sloan, Kautz, Snyder 2002): transfer vectors and matrices
computed in OpenCL, stored in NAME.prt folders, relit under SH environment lighting.

"Order L" means L SH bands (L**2 coefficients): order 5 = 25, order 8 = 64.
"""
from .mesh import PRTMesh, load_prt_mesh, prt_mesh
from .spec import TransferSpec
from .transfer import TransferTooLarge, precompute_transfer

__all__ = ["PRTMesh", "load_prt_mesh", "prt_mesh", "TransferSpec", "TransferTooLarge",
           "precompute_transfer"]
