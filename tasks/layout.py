"""Procedural apartment layouts built from primitives (pure numpy, deterministic from a layout seed).

A layout is one rectangular room (size varies) with furniture standing against the walls and a
free navigable interior. Every piece has a local frame: origin at the centre of its footprint on
the floor, +x pointing out of the wall into the room ("front"), +z up. Sizes are (depth, width,
height) along the local (x, y, z) axes.

Pieces: kitchen row on a long wall (counter, cabinet with one sliding drawer, fridge with a hinged
door whose hinge is on the outer end of the row), a table, a side table, and two obstacles (a bin
and a plant box) in corners. Which long wall holds the kitchen, the order of the row (mirror, which
sets the fridge's door side), all positions along the walls and all sizes vary with the seed.

Navigable floor: the rectangle at `NAV_MARGIN` from every wall. Furniture (including an open fridge
door or drawer) never reaches into it, so any straight drive between two points of it is
collision-free for the robot; approach legs run straight along a piece's front normal.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LAYOUT_VERSION = 1
NAV_MARGIN = 1.75  # distance from walls of the navigable rectangle (robot centre)
WALL_THICK = 0.1
WALL_HEIGHT = 1.3

# Fixed fridge / cabinet internals (local frame, see tasks/world/scene.py for the articulation build).
FRIDGE_SHELF_Z = 0.80  # top of the shelf objects stand on
FRIDGE_WALL = 0.04
FRIDGE_DOOR_T = 0.05
FRIDGE_HANDLE_Z = 1.00
DRAWER_BOTTOM_Z = 0.56  # top of the drawer's bottom plate (objects stand on it)
DRAWER_WALL_H = 0.10
DRAWER_DEPTH = 0.45
DRAWER_HANDLE_Z = 0.70
DRAWER_OPEN_MAX = 0.50
FRIDGE_OPEN_MAX = 2.0

PLAIN_RECEPTACLES = ("counter", "table", "side_table")
ALL_RECEPTACLES = PLAIN_RECEPTACLES + ("fridge", "cabinet")


@dataclass
class Piece:
    kind: str
    x: float
    y: float
    yaw: float  # direction of the local +x (front) axis in the world
    size: tuple  # (depth, width, height)
    hinge_side: int = 0  # fridge only: +1 hinge at local +y, -1 at local -y

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """Local (x, y[, z]) points [..., 2 or 3] to world."""
        local = np.asarray(local, dtype=np.float64)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        out = local.copy()
        out[..., 0] = self.x + c * local[..., 0] - s * local[..., 1]
        out[..., 1] = self.y + s * local[..., 0] + c * local[..., 1]
        return out

    def footprint_distance_sq(self, x, y):
        """Squared distance from world points (x, y) (floats or numpy arrays) to the piece's
        footprint rectangle; 0 inside it."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        lx, ly = into_frame(x - self.x, y - self.y, c, s)
        qx = np.maximum(np.abs(lx) - self.size[0] / 2, 0.0)
        qy = np.maximum(np.abs(ly) - self.size[1] / 2, 0.0)
        return qx * qx + qy * qy

    def to_dict(self) -> dict:
        return dict(kind=self.kind, x=self.x, y=self.y, yaw=self.yaw, size=list(self.size),
                    hinge_side=self.hinge_side)


@dataclass
class Layout:
    seed: int
    width: float  # along world x
    depth: float  # along world y
    pieces: dict = field(default_factory=dict)  # kind -> Piece

    @property
    def nav_box(self) -> tuple:
        """(xmin, xmax, ymin, ymax) of the navigable rectangle."""
        return (-self.width / 2 + NAV_MARGIN, self.width / 2 - NAV_MARGIN,
                -self.depth / 2 + NAV_MARGIN, self.depth / 2 - NAV_MARGIN)

    def surface_z(self, kind: str) -> float:
        p = self.pieces[kind]
        if kind == "fridge":
            return FRIDGE_SHELF_Z
        if kind == "cabinet":
            return DRAWER_BOTTOM_Z
        return float(p.size[2])

    def to_dict(self) -> dict:
        return dict(seed=self.seed, width=self.width, depth=self.depth,
                    pieces={k: v.to_dict() for k, v in self.pieces.items()})


def _wall_frame(wall: int, W: float, D: float):
    """For wall 0 (north, y=+D/2), 1 (east), 2 (south), 3 (west): (origin of the wall's inner
    face centre, along-wall unit vector, inward normal, wall length)."""
    if wall == 0:
        return np.array([0.0, D / 2]), np.array([1.0, 0.0]), np.array([0.0, -1.0]), W
    if wall == 1:
        return np.array([W / 2, 0.0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), D
    if wall == 2:
        return np.array([0.0, -D / 2]), np.array([-1.0, 0.0]), np.array([0.0, 1.0]), W
    return np.array([-W / 2, 0.0]), np.array([0.0, -1.0]), np.array([1.0, 0.0]), D


def _place(kind, wall, along, size, W, D, hinge_side=0) -> Piece:
    origin, t, n, _ = _wall_frame(wall, W, D)
    c = origin + t * along + n * (size[0] / 2)
    yaw = math.atan2(n[1], n[0])
    return Piece(kind, float(c[0]), float(c[1]), float(yaw), tuple(float(v) for v in size), hinge_side)


def make_layout(seed: int) -> Layout:
    """The layout of a scene seed (deterministic)."""
    rng = np.random.default_rng([LAYOUT_VERSION, int(seed)])
    W = float(rng.uniform(6.6, 8.0))
    D = float(rng.uniform(5.6, 7.0))
    lay = Layout(seed=int(seed), width=W, depth=D)
    kitchen_wall = int(rng.choice([0, 2]))
    mirror = int(rng.choice([-1, 1]))  # +1: fridge at the +t end of the row
    counter = (0.6, float(rng.uniform(1.3, 1.8)), float(rng.uniform(0.86, 0.94)))
    cabinet = (0.6, 0.8, 0.80)
    fridge = (0.7, 0.76, float(rng.uniform(1.55, 1.75)))
    gap = 0.04
    L = W
    # row from the counter end to the fridge end; fridge-end margin leaves room for the open door
    row = counter[1] + cabinet[1] + fridge[1] + 2 * gap
    lo, hi = -L / 2 + 0.95, L / 2 - 1.85
    start = float(rng.uniform(lo, max(lo, hi - row)))  # counter end coordinate (in mirrored axis)
    s = start
    pos = {}
    for kind, size in (("counter", counter), ("cabinet", cabinet), ("fridge", fridge)):
        pos[kind] = s + size[1] / 2
        s += size[1] + gap
    for kind, size in (("counter", counter), ("cabinet", cabinet), ("fridge", fridge)):
        lay.pieces[kind] = _place(kind, kitchen_wall, mirror * pos[kind], size, W, D)
    fp = lay.pieces["fridge"]
    # outer end direction along the wall (world) = mirror * t; local +y in world = (-sin, cos)(yaw)
    _, t, _, _ = _wall_frame(kitchen_wall, W, D)
    ly = np.array([-math.sin(fp.yaw), math.cos(fp.yaw)])
    fp.hinge_side = 1 if float(np.dot(ly, mirror * t)) > 0 else -1

    table_wall = 2 - kitchen_wall
    table = (float(rng.uniform(0.7, 0.85)), float(rng.uniform(1.0, 1.4)), 0.75)
    tl = W
    along = float(rng.uniform(-tl / 2 + 0.95 + table[1] / 2, tl / 2 - 0.95 - table[1] / 2 - 0.9))
    lay.pieces["table"] = _place("table", table_wall, along, table, W, D)

    side_wall = int(rng.choice([1, 3]))
    side = (0.5, float(rng.uniform(0.5, 0.7)), float(rng.uniform(0.6, 0.7)))
    sl = D
    along = float(rng.uniform(-sl / 2 + 1.55 + side[1] / 2, sl / 2 - 1.55 - side[1] / 2))
    lay.pieces["side_table"] = _place("side_table", side_wall, along, side, W, D)

    # obstacles: boxes in two corners of the non-kitchen walls
    for i, kind in enumerate(("bin", "plant")):
        wall = table_wall if i == 0 else 4 - side_wall
        _, _, _, length = _wall_frame(wall, W, D)
        sz = (float(rng.uniform(0.3, 0.4)), float(rng.uniform(0.3, 0.4)), float(rng.uniform(0.4, 0.9)))
        end = length / 2 - sz[1] / 2 - 0.02
        lay.pieces[kind] = _place(kind, wall, end if i == 0 else -end, sz, W, D)
    return lay


# ----------------------------------------------------------------------------------------------
# geometric queries used by the episode generator and the oracle

def approach_pose(lay: Layout, kind: str, lateral: float = 0.0, standoff: float = 0.62,
                  extra: float = 0.0) -> np.ndarray:
    """Robot base (x, y, yaw) standing in front of `kind` at `lateral` (local y), facing it, with
    its centre `standoff` + `extra` in front of the piece's front face."""
    p = lay.pieces[kind]
    xy = p.to_world(np.array([p.size[0] / 2 + standoff + extra, lateral]))
    return np.array([xy[0], xy[1], wrap_angle(p.yaw + math.pi)])


def pre_approach_pose(lay: Layout, kind: str, lateral: float = 0.0) -> np.ndarray:
    """Point on the navigable rectangle's edge in front of `kind` (start of the straight leg)."""
    p = lay.pieces[kind]
    # distance from the wall face to the nav box = NAV_MARGIN; piece centre is size[0]/2 from it
    xy = p.to_world(np.array([NAV_MARGIN + 0.05 - p.size[0] / 2, lateral]))
    return np.array([xy[0], xy[1], wrap_angle(p.yaw + math.pi)])


def into_frame(dx, dy, c, s):
    """A vector (dx, dy) expressed in a frame turned by the yaw whose cosine and sine are c, s
    (floats, numpy arrays or torch tensors)."""
    return c * dx + s * dy, -s * dx + c * dy


def wrap_angle(a):
    """An angle (float, numpy array or torch tensor) wrapped into [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def in_nav_box(lay: Layout, xy, margin: float = 0.0) -> bool:
    x0, x1, y0, y1 = lay.nav_box
    return x0 + margin <= xy[0] <= x1 - margin and y0 + margin <= xy[1] <= y1 - margin


def sample_surface_point(lay: Layout, kind: str, rng: np.random.Generator, half_extent: float):
    """(local_x, local_y) of an object centre on receptacle `kind`, in the piece frame (for the
    cabinet: in the drawer frame with the drawer closed, i.e. the same as the piece frame)."""
    p = lay.pieces[kind]
    d, w, _ = p.size
    if kind == "fridge":
        lx = d / 2 - float(rng.uniform(0.22, 0.32))
        ly = float(rng.uniform(-0.12, 0.12))
    elif kind == "cabinet":
        lx = d / 2 - DRAWER_DEPTH / 2 - 0.02 + float(rng.uniform(-0.05, 0.05))
        ly = float(rng.uniform(-0.15, 0.15))
    else:
        lx = d / 2 - float(rng.uniform(0.12, 0.22))
        margin = 0.08 + half_extent
        ly = float(rng.uniform(-w / 2 + margin, w / 2 - margin))
    return lx, ly
