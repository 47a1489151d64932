"""Map files exactly as Nav2 reads and writes them, their statistics, keepout masks, pictures.

Public API (the contract other parts code against)::

    from mapkeeper.maps import OccupancyMap, load_map, save_map, MapStats, map_stats

Importing this package is free: the names are loaded (with numpy) on first use, so nothing that
`mapkeeper validate` / `render` imports pays for numpy by accident.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mapkeeper.maps.io import OccupancyMap, load_map, save_map
    from mapkeeper.maps.mapyaml import MapMode, read_map_yaml
    from mapkeeper.maps.stats import MapStats, format_summary, map_stats, map_warnings

__all__ = [
    "MapMode",
    "MapStats",
    "OccupancyMap",
    "format_summary",
    "load_map",
    "map_stats",
    "map_warnings",
    "read_map_yaml",
    "save_map",
]

_WHERE = {
    "MapMode": "mapkeeper.maps.mapyaml",
    "OccupancyMap": "mapkeeper.maps.io",
    "load_map": "mapkeeper.maps.io",
    "read_map_yaml": "mapkeeper.maps.mapyaml",
    "save_map": "mapkeeper.maps.io",
    "MapStats": "mapkeeper.maps.stats",
    "format_summary": "mapkeeper.maps.stats",
    "map_stats": "mapkeeper.maps.stats",
    "map_warnings": "mapkeeper.maps.stats",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'mapkeeper.maps' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
