"""Moved to `workbench.maps.layers`; this path re-exports its public names."""

from workbench.maps.layers import LAYER_DTYPES, MapLayers, MapLayersError

__all__ = ["LAYER_DTYPES", "MapLayers", "MapLayersError"]
