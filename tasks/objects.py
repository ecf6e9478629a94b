"""The 20 object categories, each a primitive (shape x size x colour), distinguishable in RGB.

Every category is a single convex primitive so a suction grasp can carry it; sizes keep the
half-height <= 0.06 m and the footprint small enough for every receptacle.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Category:
    name: str
    shape: str  # box | cylinder (standing upright, so nothing rolls)
    dims: tuple  # box: half sizes (x, y, z); cylinder: (radius, half_length)
    color: tuple  # rgba
    density: float = 400.0

    @property
    def half_height(self) -> float:
        """Height of the centre above the surface the object rests on."""
        return self.dims[2] if self.shape == "box" else self.dims[1]

    @property
    def half_extent(self) -> float:
        """Largest horizontal half extent."""
        if self.shape == "box":
            return max(self.dims[0], self.dims[1])
        return self.dims[0]


_R, _G, _B = (0.85, 0.15, 0.15, 1), (0.15, 0.7, 0.2, 1), (0.15, 0.3, 0.85, 1)
_Y, _O, _P = (0.9, 0.8, 0.1, 1), (0.95, 0.5, 0.1, 1), (0.6, 0.2, 0.7, 1)
_C, _K, _W, _N = (0.1, 0.75, 0.8, 1), (0.1, 0.1, 0.1, 1), (0.92, 0.92, 0.92, 1), (0.5, 0.3, 0.15, 1)

CATEGORIES: tuple[Category, ...] = (
    Category("red_cube", "box", (0.03, 0.03, 0.03), _R),
    Category("green_cube", "box", (0.035, 0.035, 0.035), _G),
    Category("blue_block", "box", (0.05, 0.03, 0.03), _B),
    Category("yellow_brick", "box", (0.06, 0.025, 0.025), _Y),
    Category("orange_box", "box", (0.045, 0.045, 0.05), _O),
    Category("purple_slab", "box", (0.06, 0.05, 0.015), _P),
    Category("cyan_tower", "box", (0.025, 0.025, 0.06), _C),
    Category("black_cube", "box", (0.025, 0.025, 0.025), _K),
    Category("white_book", "box", (0.06, 0.04, 0.02), _W),
    Category("brown_crate", "box", (0.05, 0.05, 0.04), _N),
    Category("red_can", "cylinder", (0.035, 0.05), _R),
    Category("green_can", "cylinder", (0.03, 0.06), _G),
    Category("white_roll", "cylinder", (0.045, 0.04), _W),
    Category("brown_log", "cylinder", (0.025, 0.06), _N),
    Category("blue_puck", "cylinder", (0.045, 0.015), _B),
    Category("yellow_jar", "cylinder", (0.04, 0.045), _Y),
    Category("orange_cup", "cylinder", (0.03, 0.04), _O),
    Category("purple_vase", "cylinder", (0.025, 0.055), _P),
    Category("cyan_tin", "cylinder", (0.05, 0.025), _C),
    Category("black_can", "cylinder", (0.04, 0.035), _K),
)
NUM_CATEGORIES = len(CATEGORIES)
assert NUM_CATEGORIES == 20
