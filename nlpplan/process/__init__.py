"""Process models: milling forces (model and identification), joint-stiffness identification."""

from . import identification, milling, stiffness_identification

__all__ = ["identification", "milling", "stiffness_identification"]
