"""A Hydra ConfigSource that serves the repository's top-level sweeps/ directory as the config
group `sweep`, so `auxdistill-train -m +sweep=table4_lambda` finds sweeps/table4_lambda.yaml from
any working directory.

Hydra discovers ConfigSource plugins in the `hydra_plugins` namespace package; conf/config.yaml
puts this source on its search path with `hydra.searchpath: [auxdistill-sweeps://sweeps]`. The
path after the scheme is a directory relative to the repository root (or an absolute one).

Config path `sweep/<rest>` maps to `<directory>/<rest>`: sweeps/<name>.yaml is `sweep=<name>`, and a
sweep's own variant files in sweeps/<name>/ form the nested group `sweep/<name>` (a sweep selects one
per job with `+sweep/<name>@_global_: a,b,c` in its sweeper params). Nothing outside the group
`sweep` is exposed, so files in sweeps/ can never shadow a conf/ group.
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

from omegaconf import OmegaConf

from hydra.core.object_type import ObjectType
from hydra.plugins.config_source import ConfigLoadError, ConfigResult, ConfigSource

GROUP = "sweep"
REPO_ROOT = Path(__file__).resolve().parents[2]


class SweepsConfigSource(ConfigSource):
    def __init__(self, provider: str, path: str) -> None:
        super().__init__(provider=provider, path=path)
        directory = Path(self.path or "sweeps")
        self.directory = directory if directory.is_absolute() else REPO_ROOT / directory

    @staticmethod
    def scheme() -> str:
        return "auxdistill-sweeps"

    def _local(self, config_path: str) -> Optional[Path]:
        """`sweep[/rest]` -> <directory>[/rest]; None for paths outside the group."""
        parts = [p for p in config_path.split("/") if p]
        if not parts or parts[0] != GROUP or any(p in (".", "..") for p in parts):
            return None
        return self.directory.joinpath(*parts[1:])

    def load_config(self, config_path: str) -> ConfigResult:
        local = self._local(self._normalize_file_name(config_path))
        if local is None or not local.is_file():
            raise ConfigLoadError(f"Config not found : {local or config_path}")
        text = local.read_text(encoding="utf-8")
        return ConfigResult(
            config=OmegaConf.create(text) if text.strip() else OmegaConf.create({}),
            path=self.full_path(),
            provider=self.provider,
            header=ConfigSource._get_header_dict(text[:512]),
        )

    def available(self) -> bool:
        return self.directory.is_dir()

    def is_group(self, config_path: str) -> bool:
        if config_path == "":
            return self.available()
        local = self._local(config_path)
        return local is not None and local.is_dir()

    def is_config(self, config_path: str) -> bool:
        local = self._local(self._normalize_file_name(config_path))
        return local is not None and local.is_file()

    def list(self, config_path: str, results_filter: Optional[ObjectType]) -> List[str]:
        if config_path == "":
            if self.available() and results_filter in (None, ObjectType.GROUP):
                return [GROUP]
            return []
        local = self._local(config_path)
        if local is None or not local.is_dir():
            return []
        names: List[str] = []
        for entry in local.iterdir():
            self._list_add_result(
                files=names,
                file_path=f"{config_path}/{entry.name}",
                file_name=entry.name,
                results_filter=results_filter,
            )
        return sorted(set(names))
