"""``sunangle pick``: the regions being drawn (in sensor coordinates, every EXIF orientation),
the photo measured live as they change, and the matplotlib window."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "state": ["Picker", "RegionState", "PickedRegion"],
    "window": ["pick", "PickerView"],
})
