"""The typed robot spec: models, constrained types, loader with file:line errors."""

from mapkeeper.schema.loader import LoadedSpec, Located, load_spec, parse_spec
from mapkeeper.schema.models import RobotSpec

__all__ = ["LoadedSpec", "Located", "RobotSpec", "load_spec", "parse_spec"]
