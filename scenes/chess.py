"""``chess``: glossy lathed pieces on a glossy checker board under one small area light.

After the chess scene of the thesis (glossy pieces whose interreflections the caches must carry).
Pieces are 2-D profiles revolved by :func:`~pyclrender.scene.shapes.lathe`; squares alternate
between two Ward materials; white pieces are Phong, black ones a diffuse + GGX layer.
"""
from __future__ import annotations

import numpy as np

from pyclrender.scene import SceneBuilder, ggx, lambert, phong, ward
from pyclrender.scene.camera import Camera
from pyclrender.scene.model import Scene
from pyclrender.scene.shapes import cube, lathe, rectangle
from pyclrender.scene.transforms import compose, rotate, scale, translate

SQUARE = 0.25  # the board spans [-1, 1] in x and z, its top at y = 0


def _arc(cx: float, cy: float, r: float, a0: float, a1: float, n: int = 6) -> list:
    """Profile points on a circle about (cx, cy) from angle a0 to a1 (degrees, 0 = +radius)."""
    a = np.radians(np.linspace(a0, a1, n))
    # Round so that an arc ending on the axis gives radius exactly 0 (a pole, not a sliver ring).
    return [(max(round(cx + r * np.cos(t), 9), 0.0), cy + r * np.sin(t)) for t in a]


def _base(r: float = 0.09) -> list:
    return [(0.0, 0.0), (r, 0.0), (r, 0.018), (0.8 * r, 0.03), (0.7 * r, 0.04)]


PROFILES = {
    "pawn": _base(0.085) + [(0.035, 0.11), (0.052, 0.125), (0.03, 0.14)]
    + _arc(0.0, 0.175, 0.042, -55, 90),
    "rook": _base(0.095) + [(0.058, 0.19), (0.075, 0.205), (0.075, 0.26), (0.05, 0.26),
                            (0.05, 0.245), (0.0, 0.245)],
    "bishop": _base(0.09) + [(0.035, 0.2), (0.058, 0.215), (0.035, 0.23)]
    + _arc(0.0, 0.27, 0.048, -50, 60) + [(0.012, 0.325)] + _arc(0.0, 0.335, 0.014, -45, 90, 4),
    "queen": _base(0.1) + [(0.04, 0.26), (0.068, 0.275), (0.045, 0.29), (0.075, 0.355),
                           (0.05, 0.36)] + _arc(0.0, 0.36, 0.03, 0, 90, 4),
    "king": _base(0.1) + [(0.042, 0.28), (0.07, 0.295), (0.046, 0.31), (0.068, 0.37),
                          (0.0, 0.375)],
}

# (piece, file, rank, colour): a late-middlegame position, few enough pieces to stay small.
POSITION = [("king", 6, 0, "white"), ("rook", 5, 0, "white"), ("pawn", 5, 1, "white"),
            ("pawn", 6, 1, "white"), ("queen", 3, 3, "white"), ("bishop", 2, 2, "white"),
            ("king", 1, 7, "black"), ("rook", 3, 7, "black"), ("pawn", 1, 6, "black"),
            ("pawn", 4, 4, "black"), ("bishop", 5, 5, "black"), ("queen", 6, 6, "black")]


def square_center(file: int, rank: int) -> tuple:
    return (-1 + SQUARE * (file + 0.5), 0.0, -1 + SQUARE * (rank + 0.5))


def build(width: int = 320, height: int = 240, segments: int = 20) -> Scene:
    """The scene at ``width`` x ``height``; ``segments`` around each piece (~8k triangles)."""
    b = SceneBuilder("chess")
    b.add_material(ward("board-light", rho_s=(0.12, 0.12, 0.12), alpha=0.08,
                        kd=(0.72, 0.64, 0.5)))
    b.add_material(ward("board-dark", rho_s=(0.12, 0.12, 0.12), alpha=0.08,
                        kd=(0.2, 0.11, 0.06)))
    b.add_material(lambert("frame", (0.3, 0.18, 0.1)))
    b.add_material(lambert("table", (0.45, 0.45, 0.45)))
    b.add_material(lambert("light-backing", (0.8, 0.8, 0.8)))
    b.add_material(phong("white-piece", ks=(0.4, 0.4, 0.4), exponent=200, kd=(0.58, 0.54, 0.46)))
    b.add_material(ggx("black-piece", reflectance=(0.35, 0.35, 0.35), alpha=0.1,
                       kd=(0.04, 0.04, 0.04)))
    v, f, _ = rectangle()
    flat = rotate((1, 0, 0), -90)
    for i in range(8):
        for j in range(8):
            mat = "board-dark" if (i + j) % 2 == 0 else "board-light"
            b.add_mesh(f"square-{'abcdefgh'[i]}{j + 1}", v, f, mat,
                       transform=compose(scale(SQUARE / 2), flat,
                                         translate(square_center(i, j))))
    cv, cf, _ = cube()
    b.add_mesh("frame", cv, cf, "frame",
               transform=compose(scale((1.12, 0.06, 1.12)), translate((0, -0.062, 0))))
    b.add_mesh("table", v, f, "table", transform=compose(scale(4), flat, translate((0, -0.122, 0))))
    b.add_mesh("light", v, f, "light-backing", emission=(60.0, 56.0, 50.0),
               transform=compose(scale(0.15), rotate((1, 0, 0), 90), translate((0.6, 2.4, 0.8))))
    for k, (piece, i, j, colour) in enumerate(POSITION):
        pv, pf, pn = lathe(PROFILES[piece], segments)
        name = f"{colour}-{piece}-{'abcdefgh'[i]}{j + 1}"
        b.add_mesh(name, pv, pf, f"{colour}-piece", normals=pn,
                   transform=translate(square_center(i, j)))
        if piece == "king":  # the cross: two thin boxes on the crown
            c = np.add(square_center(i, j), (0, 0.405, 0))
            b.add_mesh(name + "-cross-v", cv, cf, f"{colour}-piece",
                       transform=compose(scale((0.01, 0.032, 0.01)), translate(c)))
            b.add_mesh(name + "-cross-h", cv, cf, f"{colour}-piece",
                       transform=compose(scale((0.026, 0.01, 0.01)),
                                         translate(c + (0, 0.008, 0))))
    b.camera = Camera(eye=(0.2, 1.55, 2.3), target=(0, 0.05, 0), up=(0, 1, 0), fov=40,
                      width=width, height=height)
    return b.build()
