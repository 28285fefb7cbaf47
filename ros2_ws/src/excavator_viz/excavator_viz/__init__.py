"""Markers for RViz and Foxglove: the perceived truck and bed, the dump goal, the paths."""
