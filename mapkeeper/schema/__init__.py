"""The typed robot spec: models, constrained types, loader with file:line errors."""

import os
import sys
import types

# mapkeeper defines no pydantic plugins. Looking for them means importing importlib.metadata and scanning
# every installed distribution's entry points, which costs a CLI start-up more than validating a spec.
# An explicit PYDANTIC_DISABLE_PLUGINS of the user's still wins.
os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")
if os.environ["PYDANTIC_DISABLE_PLUGINS"] in ("__all__", "1", "true") and "pydantic.plugin._loader" not in sys.modules:
    # With every plugin disabled pydantic's own loader returns no plugins; this stand-in does exactly that
    # without importing importlib.metadata first.
    _no_plugins = types.ModuleType("pydantic.plugin._loader", "pydantic plugins disabled (PYDANTIC_DISABLE_PLUGINS)")
    _no_plugins.get_plugins = lambda: ()  # type: ignore[attr-defined]
    sys.modules["pydantic.plugin._loader"] = _no_plugins

from mapkeeper.schema.loader import LoadedSpec, Located, load_spec, parse_spec
from mapkeeper.schema.models import RobotSpec

__all__ = ["LoadedSpec", "Located", "RobotSpec", "load_spec", "parse_spec"]
