"""Deterministic rearrangement episode generator with a versioned JSON cache.

Splits use disjoint layout seeds: train = `TRAIN_LAYOUTS` (64 layouts), eval = `EVAL_LAYOUTS`
(20 unseen layouts). Each split holds easy and hard episodes, balanced as in the paper: easy
equally over plain / open_cabinet / open_fridge, hard equally over closed_fridge / closed_cabinet,
easy and hard in equal numbers. Object categories cycle evenly over the 20 categories.

Episode (a dict, JSON-ready):
  id, layout, difficulty ("easy" | "hard"), kind (one of KINDS), category (index into
  tasks.objects.CATEGORIES), obj_receptacle (a piece kind), obj_local ([lx, ly] in the piece frame;
  for the cabinet the drawer frame with the drawer closed), goal_receptacle (plain piece),
  goal_local, goal_pos ([x, y, z] world, object centre at rest), spawn ([x, y, yaw]),
  fridge_qpos, drawer_qpos (initial joint positions).

Feasibility is checked geometrically at generation (no simulation needed, so generation takes
well under a second per thousand episodes): the object's footprint lies inside its receptacle's
surface with a margin (it rests without falling), the goal lies on a different plain receptacle
at least 0.8 m from the object, both receptacles have a collision-free approach pose whose straight
leg starts on the navigable floor, and the robot spawn is on the navigable floor, clear of every
piece. The cache file `<data_dir>/rearrange_<split>_v<VERSION>.json` carries the generator version
and a content checksum; a missing, stale or corrupt file is regenerated (and written atomically),
never half-used.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from tasks.layout import (ALL_RECEPTACLES, DRAWER_DEPTH, FRIDGE_WALL, Layout, PLAIN_RECEPTACLES, Piece,
                          approach_pose, in_nav_box, make_layout, pre_approach_pose, sample_surface_point,
                          wrap_angle)
from tasks.catalog import DIFFICULTIES, EASY_KINDS, HARD_KINDS, KINDS, SPLITS
from tasks.objects import CATEGORIES, NUM_CATEGORIES

EPISODES_VERSION = 2  # 2: every layout holds every kind (1 tied kinds to layouts)
TRAIN_LAYOUTS = tuple(range(0, 64))
EVAL_LAYOUTS = tuple(range(1000, 1020))
SPLIT_SIZES = {"train": 12000, "eval": 600}
FRIDGE_OPEN_QPOS = 1.75
DRAWER_OPEN_QPOS = 0.45
ROBOT_RADIUS = 0.36


class EpisodeFileError(RuntimeError):
    pass


def default_data_dir() -> Path:
    return Path(os.environ.get("AUXDISTILL_DATA_DIR", "data")) / "episodes"


def layout_seeds(split: str) -> tuple:
    check_split(split)
    return TRAIN_LAYOUTS if split == "train" else EVAL_LAYOUTS


def check_split(split):
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}: expected one of {SPLITS}")


def check_difficulty(difficulty):
    if difficulty not in DIFFICULTIES:
        raise ValueError(f"unknown difficulty {difficulty!r}: expected one of {DIFFICULTIES}")


# ----------------------------------------------------------------------------------------------
# geometry helpers

def _circle_hits_piece(xy, r, piece: Piece) -> bool:
    return bool(piece.footprint_distance_sq(xy[0], xy[1]) < r * r)


def robot_pose_free(lay: Layout, xy, r: float = ROBOT_RADIUS) -> bool:
    if abs(xy[0]) > lay.width / 2 - r or abs(xy[1]) > lay.depth / 2 - r:
        return False
    return not any(_circle_hits_piece(xy, r, p) for p in lay.pieces.values())


ARM_CLEARANCE = 0.08  # the arm links' half-thickness, as a margin around the reach segment
SPAWN_TURN = math.radians(15.0)


def arm_reach_free(lay: Layout, spawn, reach: float, fridge_qpos: float = 0.0) -> bool:
    """The floor under an arm that reaches `reach` m straight ahead of a robot at spawn [x, y, yaw]
    is clear: no piece's footprint, nor an open fridge door's swept disc, lies within ARM_CLEARANCE
    of the segment from the robot's body (ROBOT_RADIUS) to its reach."""
    c, s = math.cos(spawn[2]), math.sin(spawn[2])
    ds = np.linspace(ROBOT_RADIUS, reach, max(2, int(math.ceil((reach - ROBOT_RADIUS) / 0.05)) + 1))
    px, py = spawn[0] + c * ds, spawn[1] + s * ds
    if any(np.any(p.footprint_distance_sq(px, py) < ARM_CLEARANCE ** 2) for p in lay.pieces.values()):
        return False
    if fridge_qpos > 0.0:
        f = lay.pieces["fridge"]
        hinge = f.to_world(np.array([f.size[0] / 2, f.hinge_side * f.size[1] / 2]))
        door = f.size[1] + ARM_CLEARANCE
        if np.any((px - hinge[0]) ** 2 + (py - hinge[1]) ** 2 < door * door):
            return False
    return True


def spawn_for_reach(lay: Layout, spawn, reach: float, fridge_qpos: float = 0.0) -> list:
    """The spawn [x, y, yaw] turned in SPAWN_TURN steps, alternately left and right, to the nearest
    heading whose arm reach is clear (arm_reach_free); the spawn itself when it is clear or reach
    is 0 (an arm over the base). A position where no heading is clear raises (none was found in
    any split's episodes)."""
    if reach <= 0.0 or arm_reach_free(lay, spawn, reach, fridge_qpos):
        return list(spawn)
    for k in range(1, int(math.pi / SPAWN_TURN) + 1):
        for turn in (k * SPAWN_TURN, -k * SPAWN_TURN):
            cand = [spawn[0], spawn[1], float(wrap_angle(spawn[2] + turn))]
            if arm_reach_free(lay, cand, reach, fridge_qpos):
                return cand
    raise RuntimeError(f"layout {lay.seed}: no heading at spawn {spawn[:2]} leaves {reach} m ahead clear")


def object_world(lay: Layout, receptacle: str, local, category: int, drawer_qpos: float = 0.0):
    p = lay.pieces[receptacle]
    lx = local[0] + (drawer_qpos if receptacle == "cabinet" else 0.0)
    xy = p.to_world(np.array([lx, local[1]]))
    z = lay.surface_z(receptacle) + CATEGORIES[category].half_height
    return [float(xy[0]), float(xy[1]), float(z)]


def pick_lateral(lay: Layout, receptacle: str, local) -> float:
    """Lateral (piece local y) offset of the robot's approach pose for an object at `local`."""
    if receptacle == "fridge":
        return 0.0
    return float(local[1])


def _approach_ok(lay, receptacle, local, extra=0.0) -> bool:
    pose = approach_pose(lay, receptacle, pick_lateral(lay, receptacle, local), extra=extra)
    pre = pre_approach_pose(lay, receptacle, pick_lateral(lay, receptacle, local))
    return robot_pose_free(lay, pose[:2], 0.33) and in_nav_box(lay, pre[:2], -0.06)


# ----------------------------------------------------------------------------------------------

def _one_episode(lay: Layout, kind: str, category: int, rng: np.random.Generator, ep_id: int):
    cat = CATEGORIES[category]
    difficulty = "easy" if kind in EASY_KINDS else "hard"
    fridge_q, drawer_q = 0.0, 0.0
    if kind == "plain":
        rec = str(rng.choice(PLAIN_RECEPTACLES))
    elif kind.endswith("fridge"):
        rec = "fridge"
        fridge_q = FRIDGE_OPEN_QPOS if kind.startswith("open") else 0.0
    else:
        rec = "cabinet"
        drawer_q = DRAWER_OPEN_QPOS if kind.startswith("open") else 0.0
    for _ in range(50):
        obj_local = sample_surface_point(lay, rec, rng, cat.half_extent)
        goal_rec = str(rng.choice([r for r in PLAIN_RECEPTACLES if r != rec]))
        goal_local = sample_surface_point(lay, goal_rec, rng, cat.half_extent)
        obj_pos = object_world(lay, rec, obj_local, category, drawer_q)
        goal_pos = object_world(lay, goal_rec, goal_local, category)
        if np.linalg.norm(np.subtract(obj_pos[:2], goal_pos[:2])) < 0.8:
            continue
        if not (_surface_ok(lay, rec, obj_local, cat) and _surface_ok(lay, goal_rec, goal_local, cat)):
            continue
        if not (_approach_ok(lay, rec, obj_local) and _approach_ok(lay, goal_rec, goal_local)):
            continue
        x0, x1, y0, y1 = lay.nav_box
        spawn = None
        for _ in range(50):
            xy = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))
            if robot_pose_free(lay, xy):
                spawn = [xy[0], xy[1], float(rng.uniform(-math.pi, math.pi))]
                break
        if spawn is None:
            continue
        return dict(id=ep_id, layout=lay.seed, difficulty=difficulty, kind=kind, category=category,
                    obj_receptacle=rec, obj_local=[float(v) for v in obj_local], obj_pos=obj_pos,
                    goal_receptacle=goal_rec, goal_local=[float(v) for v in goal_local],
                    goal_pos=goal_pos, spawn=spawn, fridge_qpos=fridge_q, drawer_qpos=drawer_q)
    raise RuntimeError(f"layout {lay.seed}: no feasible {kind} episode found")


def _surface_ok(lay, rec, local, cat) -> bool:
    p = lay.pieces[rec]
    if rec == "fridge":
        hx, hy = p.size[0] / 2 - FRIDGE_WALL, p.size[1] / 2 - FRIDGE_WALL
        x_front = p.size[0] / 2
    elif rec == "cabinet":
        hx, hy = DRAWER_DEPTH / 2, p.size[1] / 2 - 0.06
        x_front = p.size[0] / 2
        local = (local[0] - (x_front - DRAWER_DEPTH / 2 - 0.02), local[1])
        return abs(local[0]) + cat.half_extent < hx - 0.02 and abs(local[1]) + cat.half_extent < hy
    else:
        hx, hy = p.size[0] / 2, p.size[1] / 2
    return abs(local[0]) + cat.half_extent < hx - 0.02 and abs(local[1]) + cat.half_extent < hy - 0.02


def generate(split: str) -> list:
    """All episodes of a split (deterministic)."""
    seeds = layout_seeds(split)
    n = SPLIT_SIZES[split]
    layouts = [make_layout(s) for s in seeds]
    rng = np.random.default_rng([EPISODES_VERSION, 7, SPLITS.index(split)])
    episodes = []
    for i, (layout_index, kind) in enumerate(episode_plan(n, len(layouts))):
        category = (i * 7 + i // NUM_CATEGORIES) % NUM_CATEGORIES
        episodes.append(_one_episode(layouts[layout_index], kind, category, rng, i))
    return episodes


def episode_plan(num_episodes: int, num_layouts: int) -> list:
    """(layout index, kind) of each episode. Episode i is on layout i % num_layouts, in round
    r = i // num_layouts; a layout alternates easy and hard rounds, and cycles through the easy
    kinds over its easy rounds and the hard kinds over its hard rounds, starting at an offset
    that differs between neighbouring layouts. So every layout holds every kind (the difficulty
    cannot be read off the room), each prefix of the episodes is balanced between easy and hard
    and over the kinds of each, and the whole split nearly exactly so."""
    plan = []
    for i in range(num_episodes):
        layout, r = i % num_layouts, i // num_layouts
        hard = (layout + r) % 2 == 1
        m = r // 2  # earlier rounds of this layout with the same difficulty
        kinds = HARD_KINDS if hard else EASY_KINDS
        plan.append((layout, kinds[(m + layout // 2) % len(kinds)]))
    return plan


def _checksum(episodes) -> str:
    return hashlib.sha256(json.dumps(episodes, sort_keys=True).encode()).hexdigest()


def cache_path(split: str, data_dir=None) -> Path:
    d = Path(data_dir) if data_dir is not None else default_data_dir()
    return d / f"rearrange_{split}_v{EPISODES_VERSION}.json"


def read_episode_file(path) -> list:
    """Episodes of a cache file; EpisodeFileError naming the problem when it is corrupt."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise EpisodeFileError(f"episode file {path} is unreadable or not JSON: {exc}") from exc
    if not isinstance(data, dict) or data.get("version") != EPISODES_VERSION:
        raise EpisodeFileError(f"episode file {path} has version {data.get('version') if isinstance(data, dict) else None!r}, expected {EPISODES_VERSION}")
    eps = data.get("episodes")
    if not isinstance(eps, list) or data.get("checksum") != _checksum(eps):
        raise EpisodeFileError(f"episode file {path} fails its checksum (truncated or edited)")
    return eps


def load_episodes(split: str, data_dir=None) -> list:
    """Episodes of `split`, from the cache, (re)generating it when missing or corrupt."""
    check_split(split)
    path = cache_path(split, data_dir)
    if path.exists():
        try:
            return read_episode_file(path)
        except EpisodeFileError as exc:
            import sys

            print(f"warning: {exc}; regenerating it", file=sys.stderr)  # one line (warnings.warn took two)
    eps = generate(split)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(dict(version=EPISODES_VERSION, split=split, checksum=_checksum(eps), episodes=eps), f)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 made a shared cache unreadable to others
    os.replace(tmp, path)
    return eps


def filter_episodes(episodes: list, difficulty: str = "all", receptacles=None, kinds=None) -> list:
    """The episodes of a difficulty, object receptacles and episode kinds (None: all of them)."""
    check_difficulty(difficulty)
    out = [e for e in episodes if difficulty == "all" or e["difficulty"] == difficulty]
    if kinds is not None:
        bad = sorted(set(kinds) - set(KINDS))
        if bad:
            raise ValueError(f"unknown episode kinds {bad}: expected some of {KINDS}")
        out = [e for e in out if e["kind"] in kinds]
    if receptacles is not None:
        # "open" is the category of every open receptacle (the paper's relevance table and the
        # config speak in categories: open / fridge / cabinet); specific names also work.
        allowed = set()
        for r in receptacles:
            if r == "open":
                allowed.update(PLAIN_RECEPTACLES)
            elif r in ALL_RECEPTACLES:
                allowed.add(r)
            else:
                raise ValueError(f"unknown receptacle {r!r}: expected 'open' or one of {ALL_RECEPTACLES}")
        out = [e for e in out if e["obj_receptacle"] in allowed]
    if not out:
        raise ValueError(f"no episodes left for difficulty={difficulty!r} receptacles={receptacles!r} "
                         f"kinds={kinds!r}")
    return out
