"""Parts: their two types and three states, as the world's arrays store them."""

from __future__ import annotations

GOOD, SCRAP = 0, 1
"""Part types (``part_type`` values)."""
PART_TYPES = ("good", "scrap")
"""Type names, indexed by type."""
FLOOR, CARRIED, PLACED = 0, 1, 2
"""Part states (``part_state`` values): on the floor, carried by a robot, placed in an area."""
