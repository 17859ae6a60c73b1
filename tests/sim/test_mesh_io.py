"""Finger meshes from files: OBJ/NPZ reading, the voxel tetrahedraliser, and the shipped tapered finger."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.errors import InputError
from softact.sim.mesh import rounded_cylinder_mesh
from softact.sim.mesh_io import (
    check_closed_surface,
    load_finger_mesh,
    read_obj,
    section_radii,
    surface_volume,
    tapered_finger_surface,
    tetrahedralize_finger_surface,
    write_obj,
)

ROOT = Path(__file__).resolve().parents[2]


def _box_surface(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 12 outward triangles of an axis-aligned box."""
    v = np.array([[hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    f = [[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads]
    return v, np.array(f)


def test_section_radii_of_a_box_match_the_analytic_ray_lengths(rng) -> None:
    """Horizontal rays from the axis reach a box's sides at the analytic distances; a hole is rejected."""
    lo, hi = np.array([-0.01, -0.006, 0.0]), np.array([0.01, 0.006, 0.05])
    v, f = _box_surface(lo, hi)
    check_closed_surface(f)
    assert surface_volume(v, f) == pytest.approx(np.prod(hi - lo), rel=1e-12)
    theta = rng.uniform(-np.pi, np.pi, 200)
    z = rng.uniform(0.001, 0.049, 200)
    c, s = np.cos(theta), np.sin(theta)
    with np.errstate(divide="ignore"):
        expected = np.minimum(np.abs(0.01 / c), np.abs(0.006 / s))
    np.testing.assert_allclose(section_radii(theta, z, v, f), expected, rtol=1e-9)
    # Two boxes side by side: a ray from the axis inside one crosses the other as well.
    v2, f2 = _box_surface(lo + [0.03, 0.0, 0.0], hi + [0.03, 0.0, 0.0])
    with pytest.raises(InputError, match="star-shaped"):
        section_radii(np.zeros(1), np.full(1, 0.02), np.vstack([v, v2]), np.vstack([f, f2 + 8]))


def test_sharp_cornered_section_is_rejected_not_inverted() -> None:
    """A square-section box would invert tets at its corners under the radial scaling: an input error."""
    v, f = _box_surface(np.array([-0.008, -0.008, 0.0]), np.array([0.008, 0.008, 0.031]))
    with pytest.raises(InputError, match="inverts"):
        tetrahedralize_finger_surface(v, f, 0.005)


def test_rounded_cylinder_surface_gives_the_built_in_mesh() -> None:
    """Tetrahedralising a fine rounded-cylinder surface reproduces the built-in mesh; the volume converges."""
    r, length = 0.008, 0.088
    v, f = tapered_finger_surface(base_radius=r, tip_radius=r, length=length, aspect=1.0, rings=20,
                                  segments=48, dome_rings=12)
    built_in = rounded_cylinder_mesh(r, length, 0.0053)
    mesh = tetrahedralize_finger_surface(v, f, 0.0053)
    np.testing.assert_array_equal(mesh.tets, built_in.tets)
    # The surface is a 48-gon (radius within 0.2 % of r) with a 12-ring dome (chords within 1 % of
    # r), so node positions agree to well under 0.25 mm.
    np.testing.assert_allclose(mesh.vertices, built_in.vertices, atol=2.5e-4)
    exact = surface_volume(v, f)
    errors = [abs(tetrahedralize_finger_surface(v, f, c).tet_volumes().sum() / exact - 1) for c in (0.008, 0.004)]
    assert errors[1] < errors[0] < 0.15 and errors[1] < 0.04


def test_obj_and_npz_files_load(tmp_path) -> None:
    """OBJ round-trips; an NPZ tet mesh is used as it is; bad files are input errors naming the problem."""
    v, f = tapered_finger_surface(rings=6, segments=8, dome_rings=3)
    write_obj(tmp_path / "f.obj", v, f, header="test")
    v2, f2 = read_obj(tmp_path / "f.obj")
    np.testing.assert_allclose(v2, v, atol=1e-6)
    np.testing.assert_array_equal(f2, f)
    cyl = rounded_cylinder_mesh(0.008, 0.088, 0.008)
    np.savez(tmp_path / "tets.npz", vertices=cyl.vertices, tets=cyl.tets)
    loaded = load_finger_mesh(tmp_path / "tets.npz", cell=0.001)
    np.testing.assert_array_equal(loaded.tets, cyl.tets)
    np.savez(tmp_path / "bad.npz", vertices=cyl.vertices, tetrahedra=cyl.tets)
    with pytest.raises(InputError, match="'tets'"):
        load_finger_mesh(tmp_path / "bad.npz", cell=0.005)
    with pytest.raises(InputError, match="not a closed surface"):
        check_closed_surface(f[:-1])
    np.savez(tmp_path / "shifted.npz", vertices=cyl.vertices + [0.0, 0.0, 0.01], tets=cyl.tets)
    with pytest.raises(InputError, match="z = 0"):
        load_finger_mesh(tmp_path / "shifted.npz", cell=0.005)
    with pytest.raises(InputError, match="not found"):
        load_finger_mesh(tmp_path / "missing.obj", cell=0.005)


def test_shipped_tapered_finger_mesh() -> None:
    """meshes/finger_tapered.obj is the generator's output and tetrahedralises to a valid finger body."""
    v, f = read_obj(ROOT / "meshes" / "finger_tapered.obj")
    gv, gf = tapered_finger_surface()
    np.testing.assert_allclose(v, gv, atol=1e-6)
    np.testing.assert_array_equal(f, gf)
    mesh = load_finger_mesh("meshes/finger_tapered.obj", cell=0.0053)
    assert np.all(mesh.tet_volumes() > 0)
    assert mesh.vertices[:, 2].min() == 0.0 and mesh.vertices[:, 2].max() > 0.08
    assert mesh.tet_volumes().sum() == pytest.approx(surface_volume(v, f), rel=0.06)


def test_hand_with_mesh_fingers_bends_the_commanded_way() -> None:
    """A finger body loaded from meshes/ couples every capsule and curls inward under +τx."""
    pytest.importorskip("newton")
    from softact.sim.config import FingerConfig, HandSimConfig
    from softact.sim.simulator import HandSimBuilder

    finger = FingerConfig(mesh="meshes/finger_tapered.obj", cell=0.006)
    cfg = HandSimConfig(num_fingers=1, ground=False, gravity=(0.0, 0.0, 0.0), finger=finger)
    sim = HandSimBuilder(cfg).finalize(device="cpu")
    assert len(sim.layout.mesh.vertices) == sim.layout.particles_per_world
    tip0 = sim.fingertip_positions_ee()[0, 0]
    tau = np.zeros((1, 14))
    tau[0, 0::2] = 0.01
    sim.set_actuation(tau)
    sim.step(60)
    d = sim.fingertip_positions_ee()[0, 0] - tip0
    frame = sim.layout.base_local[0, :3, :3]  # columns: x flexion axis, y radial, z finger axis
    local = frame.T @ d
    assert sim.is_finite()
    assert local[1] < -2e-3 and abs(local[0]) < 0.05 * abs(local[1])  # curls toward −y local


def test_finger_mesh_in_mm_is_rejected_before_meshing(tmp_path) -> None:
    """A finger mesh file written in mm (extent > 0.5 m) is an InputError with the 'mm given?' hint, for OBJ and NPZ."""
    v, f = tapered_finger_surface(rings=6, segments=8, dome_rings=3)
    write_obj(tmp_path / "mm.obj", v * 1000.0, f)
    with pytest.raises(InputError, match=r"mm\.obj: the finger spans 88 m along z .*mm given\?"):
        load_finger_mesh(tmp_path / "mm.obj", cell=0.0053)
    np.savez(tmp_path / "mm.npz", vertices=v * 1000.0, faces=f)
    with pytest.raises(InputError, match=r"mm\.npz: the finger spans .*mm given\?"):
        load_finger_mesh(tmp_path / "mm.npz", cell=0.0053)
