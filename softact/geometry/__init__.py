"""Surface geometry of the hand: mesh graph, geodesics, heat kernel, alignment, rotations."""

from softact.geometry.alignment import fit_plane, procrustes, rotation_between
from softact.geometry.geodesic import SurfaceGeodesics, mesh_edges, surface_graph
from softact.geometry.transforms import matrix_to_quat, quat_to_matrix

__all__ = [
    "SurfaceGeodesics",
    "fit_plane",
    "matrix_to_quat",
    "mesh_edges",
    "procrustes",
    "quat_to_matrix",
    "rotation_between",
    "surface_graph",
]
