"""Views of scan data (3D point clouds, fitted arcs, the probe)."""

from sarco_gui.gui.views.cloud3d import CloudView3D

__all__ = ["CloudView3D"]
