"""scripts/build_device_bundle.py's pruning, on a fake unpacked bundle (the download is not run)."""
from __future__ import annotations

from pathlib import Path

from tests.script_modules import load_script

bundle = load_script("build_device_bundle")


def _touch(root: Path, rel: str, text: str = "x") -> None:
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)


def test_prune_keeps_what_runs_there(tmp_path):
    a = "mani_skill/assets/"
    _touch(tmp_path, a + "robots/fetch/fetch.urdf", '<mesh filename="fetch_description/meshes/base.dae"/>')
    _touch(tmp_path, a + "robots/panda/panda_v2.urdf", '<mesh filename="franka_description/meshes/visual/l0.glb"/>')
    keep = [a + "robots/fetch/fetch_description/meshes/base.dae",
            a + "robots/fetch/fetch_description/meshes/base.png",  # beside a referenced mesh
            a + "robots/panda/franka_description/meshes/visual/l0.glb",
            a + "robots/panda/panda_v2.srdf", a + "partnet_mobility/meta/info.json",
            "mani_skill/utils/scene_builder/table/assets/table.glb",
            "mani_skill/utils/scene_builder/replicacad/builder.py", "sapien/oidn_library/libOIDN.so",
            "jedi/__init__.py"]
    drop = [a + "robots/panda/realsense2_description/meshes/d435.dae", a + "robots/koch/arm.stl",
            a + "environment_maps/sky.ktx", "mani_skill/utils/scene_builder/replicacad/metadata/scene.bin",
            "sapien/include/sapien.h", "jedi/third_party/typeshed/stdlib/os.pyi", "bin/tool"]
    for rel in keep + drop:
        _touch(tmp_path, rel)
    bundle.prune(tmp_path)
    assert [rel for rel in keep if not (tmp_path / rel).exists()] == []
    assert [rel for rel in drop if (tmp_path / rel).exists()] == []
    assert not (tmp_path / a / "environment_maps").exists()  # emptied folders go too


def test_every_bundled_package_is_pinned():
    assert set(bundle.pins(bundle.PACKAGES)) == set(bundle.PACKAGES)
