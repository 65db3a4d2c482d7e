"""The object library: multi-material objects with known friction (JSON data files)."""

from .library import (
    FORMAT,
    ObjectSpec,
    Part,
    Primitive,
    list_objects,
    load_object,
    object_dir,
    part_index,
    raycast,
    sample_surface,
    signed_distance,
    true_friction,
)
from .strokes import (
    MIN_SIDE_HEIGHT,
    StrokeCheck,
    check_stroke,
    choose_stroke,
    hand_placed_stroke,
    hand_press_direction,
    surface_normal,
)

__all__ = [
    "FORMAT", "ObjectSpec", "Part", "Primitive", "list_objects", "load_object", "object_dir",
    "part_index", "raycast", "sample_surface", "signed_distance", "true_friction",
    "MIN_SIDE_HEIGHT", "StrokeCheck", "check_stroke", "choose_stroke", "surface_normal",
    "hand_press_direction", "hand_placed_stroke",
]
