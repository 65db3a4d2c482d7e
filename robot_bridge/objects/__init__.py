"""The object library: multi-material objects with known friction (JSON data files)."""

from fgrasp_core.lazy import lazy_exports

# Each public name -> the module defining it, imported on first use (fgrasp_core.lazy):
# ``import robot_bridge.objects`` loads none of them.
_WHERE = {
    "FORMAT": ".types",
    "ObjectSpec": ".types",
    "Part": ".types",
    "Primitive": ".types",
    "list_objects": ".library",
    "load_object": ".library",
    "parse_object": ".parsing",
    "object_dir": ".library",
    "part_index": ".geometry",
    "raycast": ".geometry",
    "sample_surface": ".geometry",
    "signed_distance": ".geometry",
    "true_friction": ".geometry",
    "MIN_SIDE_HEIGHT": ".strokes",
    "StrokeCheck": ".strokes",
    "check_stroke": ".strokes",
    "choose_stroke": ".strokes",
    "surface_normal": ".strokes",
    "hand_press_direction": ".strokes",
    "hand_placed_stroke": ".strokes",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
