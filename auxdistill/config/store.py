"""Registers the schemas in Hydra's ConfigStore so conf/*.yaml extend typed configs."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from auxdistill.config import schema

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
SWEEPS_DIR = Path(__file__).resolve().parents[2] / "sweeps"

# group name -> schema of the config objects in that group (the type of TrainConfig's field)
GROUP_SCHEMAS = {
    "task": schema.TaskConfig,
    "aux": schema.AuxConfig,
    "method": schema.MethodConfig,
    "policy": schema.PolicyConfig,
    "ppo": schema.PPOConfig,
    "sim": schema.SimConfig,
    "obs": schema.ObsConfig,
    "scale": schema.ScaleConfig,
}


def register_schemas() -> None:
    """Only the root schema: it types every group's node (task: TaskConfig, ...), so a group
    file is checked against its schema when merged there. Group schemas stored in the groups
    themselves were selectable options (method=method_schema trained as the schema defaults)."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=schema.TrainConfig)
    # auxdistill-bench's root: its sim group typed as training's (the bench's own keys are its yaml's)
    cs.store(name="bench_schema", node={"sim": schema.SimConfig})


register_schemas()


def compose_config(overrides: Sequence[str], return_hydra_config: bool = False) -> DictConfig:
    """The training config for auxdistill-train overrides, composed outside a Hydra app (scripts,
    tests); not validated."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides), return_hydra_config=return_hydra_config)
