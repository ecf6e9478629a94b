"""auxdistill-train: composes conf/config.yaml, validates it and (for now) prints it."""
from __future__ import annotations

import hydra
from omegaconf import DictConfig, OmegaConf

from auxdistill.cli import CONFIG_PATH, report_config_errors
from auxdistill.config import validate


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
@report_config_errors
def main(cfg: DictConfig) -> None:
    validate(cfg)
    print(OmegaConf.to_yaml(cfg, resolve=True))


if __name__ == "__main__":
    main()
