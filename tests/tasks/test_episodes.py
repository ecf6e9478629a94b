"""Episode generator: determinism, split disjointness, balance, feasibility, cache robustness."""
from __future__ import annotations

import collections
import json

import numpy as np
import pytest

from tasks import episodes as E
from tasks import layout as L
from tasks.objects import CATEGORIES, NUM_CATEGORIES


def test_generator_deterministic():
    assert E.generate("eval") == E.generate("eval")
    assert L.make_layout(3).to_dict() == L.make_layout(3).to_dict()
    assert L.make_layout(3).to_dict() != L.make_layout(4).to_dict()


def test_splits_disjoint_and_sized():
    train, ev = E.load_episodes("train"), E.load_episodes("eval")
    tl, el = {e["layout"] for e in train}, {e["layout"] for e in ev}
    assert len(tl) >= 60 and len(el) >= 20
    assert not tl & el
    assert 11000 <= len(train) <= 13000
    # held-out layouts really differ (not just their seeds)
    sig = lambda s: json.dumps(L.make_layout(s).to_dict()["pieces"], sort_keys=True)  # noqa: E731
    assert not {sig(s) for s in tl} & {sig(s) for s in el}


@pytest.mark.parametrize("split", ["train", "eval"])
def test_balance(split):
    eps = E.load_episodes(split)
    diff = collections.Counter(e["difficulty"] for e in eps)
    assert diff["easy"] == diff["hard"]
    kinds = collections.Counter(e["kind"] for e in eps)
    for group in (E.EASY_KINDS, E.HARD_KINDS):
        counts = [kinds[k] for k in group]
        assert max(counts) - min(counts) <= 2, kinds
    cats = collections.Counter(e["category"] for e in eps)
    assert len(cats) == NUM_CATEGORIES and max(cats.values()) - min(cats.values()) <= len(eps) // NUM_CATEGORIES // 5 + 1


@pytest.mark.parametrize("split", ["train", "eval"])
def test_every_layout_holds_every_kind_in_equal_shares(split):
    """The room must not give the difficulty away: each layout cycles through all five kinds
    (within each difficulty its kinds differ by at most one episode)."""
    by_layout = collections.defaultdict(collections.Counter)
    for e in E.load_episodes(split):
        by_layout[e["layout"]][e["kind"]] += 1
    assert len(by_layout) == len(E.layout_seeds(split))
    for layout, kinds in by_layout.items():
        assert set(kinds) == set(E.KINDS), layout
        for group in (E.EASY_KINDS, E.HARD_KINDS):
            counts = [kinds[k] for k in group]
            assert max(counts) - min(counts) <= 1, (layout, kinds)


def test_every_prefix_of_the_plan_is_balanced():
    """Taking the first N episodes of a difficulty (as evaluation does) gives its kinds in turn."""
    plan = E.episode_plan(600, 20)
    for group in (E.EASY_KINDS, E.HARD_KINDS):
        kinds = [k for _, k in plan if k in group]
        for n in range(len(group), 60):
            counts = collections.Counter(kinds[:n])
            assert max(counts.values()) - min(counts[k] for k in group) <= 2, (group, n)


def test_episode_feasibility_geometry():
    for e in E.load_episodes("eval"):
        lay = L.make_layout(e["layout"])
        assert E.robot_pose_free(lay, e["spawn"][:2]) and L.in_nav_box(lay, e["spawn"][:2])
        assert e["goal_receptacle"] in L.PLAIN_RECEPTACLES and e["goal_receptacle"] != e["obj_receptacle"]
        assert np.linalg.norm(np.subtract(e["obj_pos"][:2], e["goal_pos"][:2])) >= 0.8
        z = lay.surface_z(e["goal_receptacle"]) + CATEGORIES[e["category"]].half_height
        assert abs(e["goal_pos"][2] - z) < 1e-6
        assert (e["kind"] in ("closed_fridge", "closed_cabinet")) == (e["difficulty"] == "hard")


def test_corrupt_cache_is_regenerated(tmp_path, capsys):
    path = E.cache_path("eval", tmp_path)
    eps = E.load_episodes("eval", tmp_path)
    assert path.exists()
    assert path.stat().st_mode & 0o044 == 0o044  # readable by others (mkstemp's 0600 was not)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # truncated
    with pytest.raises(E.EpisodeFileError, match="unreadable or not JSON"):
        E.read_episode_file(path)
    capsys.readouterr()
    assert E.load_episodes("eval", tmp_path) == eps
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("warning: ") and "regenerating it" in err
    data = json.loads(path.read_text())
    data["episodes"][0]["spawn"][0] += 1.0  # edited: checksum fails, never half-used
    path.write_text(json.dumps(data))
    with pytest.raises(E.EpisodeFileError, match="checksum"):
        E.read_episode_file(path)
    assert E.load_episodes("eval", tmp_path) == eps
    data["version"] = -1
    path.write_text(json.dumps(data))
    with pytest.raises(E.EpisodeFileError, match="version"):
        E.read_episode_file(path)


def test_bad_split_and_difficulty():
    with pytest.raises(ValueError, match="unknown split 'test'"):
        E.load_episodes("test")
    with pytest.raises(ValueError, match="unknown difficulty 'medium'"):
        E.filter_episodes(E.load_episodes("eval"), "medium")
    with pytest.raises(ValueError, match="unknown receptacle 'sofa'"):
        E.filter_episodes(E.load_episodes("eval"), "all", ["sofa"])
    with pytest.raises(ValueError, match=r"unknown episode kinds \['ajar'\]"):
        E.filter_episodes(E.load_episodes("eval"), "all", None, ["plain", "ajar"])


def test_table2_kinds_keep_every_easy_episode_and_the_closed_fridge():
    """The paper's Table 2 distribution: all easy episodes (the open drawer included) and the
    hard ones with the object in the closed fridge."""
    from auxdistill.config.schema import EPISODE_KINDS

    from auxdistill.config.schema import EASY_EPISODE_KINDS, HARD_EPISODE_KINDS

    assert (EASY_EPISODE_KINDS, HARD_EPISODE_KINDS, EPISODE_KINDS) == (E.EASY_KINDS, E.HARD_KINDS, E.KINDS)
    eps = E.load_episodes("eval")
    table2 = E.filter_episodes(eps, "all", None, ["plain", "open_cabinet", "open_fridge", "closed_fridge"])
    easy = [e for e in eps if e["difficulty"] == "easy"]
    assert [e["id"] for e in table2 if e["difficulty"] == "easy"] == [e["id"] for e in easy]
    assert {e["kind"] for e in table2 if e["difficulty"] == "hard"} == {"closed_fridge"}
    assert E.filter_episodes(eps, "hard", None, ["closed_fridge"]) == [e for e in table2 if e["difficulty"] == "hard"]


def test_open_receptacle_category_selects_every_open_surface():
    eps = E.load_episodes("eval")
    opened = E.filter_episodes(eps, "all", ["open"])
    assert opened and {e["obj_receptacle"] for e in opened} <= set(L.PLAIN_RECEPTACLES)
    assert len(opened) == sum(e["obj_receptacle"] in L.PLAIN_RECEPTACLES for e in eps)
    both = E.filter_episodes(eps, "all", ["open", "fridge"])
    assert len(both) == len(opened) + sum(e["obj_receptacle"] == "fridge" for e in eps)


def test_episode_counts_follow_the_cache_file(tmp_path):
    """episode_list_sizes keeps a cache file's episodes while the file is unchanged, and reads
    them again once it changes."""
    import tasks.registry as TE

    eps = E.load_episodes("eval")
    path = E.cache_path("eval", tmp_path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(episodes):
        path.write_text(json.dumps(dict(version=E.EPISODES_VERSION, split="eval", checksum=E._checksum(episodes),
                                        episodes=episodes)))

    write(eps)
    assert TE.episode_list_sizes("FetchRearrange-v0", "eval", data_dir=tmp_path) == {"all": len(eps)}
    write(eps[:10])
    assert TE.episode_list_sizes("FetchRearrange-v0", "eval", data_dir=tmp_path) == {"all": 10}


# ----------------------------------------------------------------------------------------------
# spawns under an arm held ahead (world.rest_pose=forward)
def _facing(lay, kind, standoff):
    """A spawn `standoff` m in front of piece `kind`'s centre front, facing it."""
    p = lay.pieces[kind]
    front = p.to_world(np.array([p.size[0] / 2 + standoff, 0.0]))
    return [float(front[0]), float(front[1]), float(L.wrap_angle(p.yaw + np.pi))]


def test_a_spawn_facing_a_piece_within_the_arms_reach_is_turned_to_the_nearest_clear_heading():
    lay = L.make_layout(1000)
    spawn = _facing(lay, "counter", 0.5)  # the body clears the counter, the arm's 0.75 m would not
    assert E.robot_pose_free(lay, spawn[:2]) and not E.arm_reach_free(lay, spawn, 0.75)
    turned = E.spawn_for_reach(lay, spawn, 0.75)
    assert turned[:2] == spawn[:2] and E.arm_reach_free(lay, turned, 0.75)
    k = round(abs(L.wrap_angle(turned[2] - spawn[2])) / E.SPAWN_TURN)
    assert abs(abs(L.wrap_angle(turned[2] - spawn[2])) - k * E.SPAWN_TURN) < 1e-9
    # the nearest: every smaller turn, either way, leaves the arm over the counter
    for j in range(1, k):
        for sgn in (1, -1):
            assert not E.arm_reach_free(lay, [spawn[0], spawn[1], spawn[2] + sgn * j * E.SPAWN_TURN], 0.75)


def test_a_clear_spawn_and_an_arm_over_the_base_keep_the_spawn():
    lay = L.make_layout(1000)
    far = _facing(lay, "counter", 1.2)
    assert E.spawn_for_reach(lay, far, 0.75) == far
    near = _facing(lay, "counter", 0.5)
    assert E.spawn_for_reach(lay, near, 0.0) == near


def test_an_open_fridge_door_blocks_the_arm_where_the_closed_fridge_does_not():
    lay = L.make_layout(1000)
    f = lay.pieces["fridge"]
    # 0.35 m out from the fridge front, past its hinge-side edge, heading along the front away
    # from the fridge: over the floor the open door sweeps (within its width of the hinge)
    start = f.to_world(np.array([f.size[0] / 2 + 0.35, f.hinge_side * (f.size[1] / 2 + 0.1)]))
    yaw = float(L.wrap_angle(f.yaw + f.hinge_side * np.pi / 2))
    spawn = [float(start[0]), float(start[1]), yaw]
    assert E.arm_reach_free(lay, spawn, 0.75, fridge_qpos=0.0)
    assert not E.arm_reach_free(lay, spawn, 0.75, fridge_qpos=1.75)


def test_every_episode_spawn_has_a_clear_heading_for_the_forward_arm():
    from tasks.world.robot import REST_POSES

    reach = REST_POSES["forward"].reach
    turned = 0
    for e in E.load_episodes("eval"):
        lay = L.make_layout(e["layout"])
        s = E.spawn_for_reach(lay, e["spawn"], reach, e["fridge_qpos"])
        assert E.arm_reach_free(lay, s, reach, e["fridge_qpos"])
        turned += s != e["spawn"]
    assert turned < 0.05 * len(E.load_episodes("eval"))  # the nav box keeps most headings clear (measured: 1)
