"""Config: typed schemas (schema.py), Hydra registration and composition (store.py), and the
single validation step (validate.py)."""
from auxdistill.config.schema import TrainConfig
from auxdistill.config.validate import ConfigError, validate

__all__ = ["ConfigError", "TrainConfig", "validate"]
