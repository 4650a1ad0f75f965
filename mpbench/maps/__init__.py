"""Drivable-area maps: one raster type (`raster.DrivableMap`) and a backend per source."""
