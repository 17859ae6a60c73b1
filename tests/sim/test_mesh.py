"""Tet meshes and configs of the soft-hand simulator (no Warp needed)."""

from __future__ import annotations

import numpy as np
import pytest

from softact.errors import ConfigError
from softact.sim.config import FingerConfig, HandSimConfig, MaterialConfig
from softact.sim.mesh import box_mesh, rounded_cylinder_mesh


def test_box_mesh_volume_mass_and_conformity() -> None:
    """A box mesh has positive tets summing to the box volume and a closed, conforming surface."""
    size = (0.06, 0.01, 0.012)
    mesh = box_mesh(size, (6, 2, 3))
    vol = mesh.tet_volumes()
    assert np.all(vol > 0)
    assert vol.sum() == pytest.approx(np.prod(size), rel=1e-9)
    assert mesh.node_masses(1000.0).sum() == pytest.approx(1000.0 * np.prod(size), rel=1e-9)
    faces = mesh.surface_triangles()
    a, b, c = (mesh.vertices[faces[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
    sx, sy, sz = size
    # A non-conforming split would leave interior faces unmatched and inflate the "surface".
    assert area == pytest.approx(2 * (sx * sy + sy * sz + sx * sz), rel=1e-9)
    # Divergence theorem on the outward-oriented surface recovers the volume.
    assert np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0 == pytest.approx(np.prod(size), rel=1e-9)


def test_rounded_cylinder_shape() -> None:
    """The finger mesh spans z in [0, L], stays within the radius and has a volume near the analytic one."""
    r, length = 0.008, 0.088
    mesh = rounded_cylinder_mesh(r, length, 0.004)
    assert np.all(mesh.tet_volumes() > 0)
    assert mesh.vertices[:, 2].min() == 0.0 and mesh.vertices[:, 2].max() == pytest.approx(length)
    assert np.linalg.norm(mesh.vertices[:, :2], axis=1).max() <= r * (1 + 1e-9)
    exact = np.pi * r**2 * (length - r) + 2.0 / 3.0 * np.pi * r**3
    assert 0.8 * exact < mesh.tet_volumes().sum() <= 1.02 * exact


def test_lame_parameters_and_validation() -> None:
    """Lamé parameters follow E and ν; invalid fields raise a ConfigError naming the field."""
    m = MaterialConfig()
    assert m.lame_mu == pytest.approx(127e3 / (2 * 1.48))
    assert m.lame_lambda == pytest.approx(127e3 * 0.48 / (1.48 * 0.04))
    with pytest.raises(ConfigError, match="poisson_ratio"):
        MaterialConfig(poisson_ratio=0.5)
    with pytest.raises(ConfigError, match="length"):
        FingerConfig(length=0.05)
    with pytest.raises(ConfigError, match="ee_quaternion"):
        HandSimConfig(ee_quaternion=(0.0, 0.0, 0.0, 2.0))
    assert HandSimConfig().actuation_dim == 14


def test_presets_load() -> None:
    """configs/sim.yaml equals the dataclass defaults; the coarse preset only changes the cell."""
    from pathlib import Path

    from softact.config import load_config

    root = Path(__file__).resolve().parents[2] / "configs"
    assert load_config(HandSimConfig, root / "sim.yaml") == HandSimConfig()
    coarse = load_config(HandSimConfig, root / "sim_coarse.yaml")
    assert coarse.finger.cell == 0.008 and coarse.finger.radius == HandSimConfig().finger.radius


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (dict(length=88.0), r"^length: must be <= 0\.5 m \(a hand-scale length in metres; mm given\?\), got 88"),
        (dict(radius=8.0), r"^radius: must be <= 0\.5 m .*mm given\?"),
        (dict(capsule_length=10.0), r"^capsule_length: must be <= 0\.5 m .*mm given\?"),
        (dict(cell=5.3), r"^cell: must be <= 0\.5 m .*mm given\?"),
        (dict(cell=0.012), r"^cell: must be <= capsule_length 0\.01 m"),
        (dict(cell=0.0095, radius=0.009, capsule_radius=0.002), r"^cell: must be <= radius 0\.009 m"),
    ],
)
def test_finger_lengths_in_mm_and_cells_too_coarse_are_config_errors(kwargs: dict, pattern: str) -> None:
    """FingerConfig rejects mm-scale lengths (> 0.5 m) and a cell coarser than a capsule or the radius, naming the field."""
    with pytest.raises(ConfigError, match=pattern):
        FingerConfig(**kwargs)
    assert FingerConfig(cell=0.0095, radius=0.009, capsule_radius=0.002, mesh="meshes/finger_tapered.obj").cell == 0.0095


def test_scene_lengths_in_mm_are_config_errors() -> None:
    """HandSimConfig, SolverConfig and ObjectConfig reject lengths above 0.5 m with the 'mm given?' hint."""
    from softact.sim.config import ObjectConfig, SolverConfig

    with pytest.raises(ConfigError, match=r"^base_radius: must be <= 0\.5 m .*mm given\?"):
        HandSimConfig(base_radius=30.0)
    with pytest.raises(ConfigError, match=r"^particle_radius: must be <= 0\.5 m .*mm given\?"):
        SolverConfig(particle_radius=1.0)
    with pytest.raises(ConfigError, match=r"^size: must be <= 0\.5 m each .*mm given\?"):
        ObjectConfig(kind="sphere", size=(20.0, 0.0, 0.0))


def test_uncoupled_capsule_is_a_config_error_before_warp_starts() -> None:
    """A finger whose spine capsules get no FEM node raises ConfigError from add_hand before the builder is touched."""
    from softact.sim.builder import add_hand

    cfg = HandSimConfig(num_fingers=1, finger=FingerConfig(cell=0.008, coupling_radius=1e-4))
    with pytest.raises(ConfigError, match=r"spine capsule\(s\) .* have no FEM node within coupling_radius"):
        add_hand(None, cfg)


def test_sim_quaternion_helpers_are_xyzw(rng: np.random.Generator) -> None:
    """softact.sim.builder's quat_xyzw_to_matrix is softact.geometry's (w, x, y, z) quat_to_matrix on rolled quaternions; matrix_to_quat_xyzw inverts it."""
    from softact.geometry import quat_to_matrix
    from softact.sim.builder import matrix_to_quat_xyzw, quat_xyzw_to_matrix

    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_allclose(quat_xyzw_to_matrix(q), quat_to_matrix(np.roll(q, 1, axis=1)), atol=1e-12)
    back = matrix_to_quat_xyzw(quat_xyzw_to_matrix(q))
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-9)  # same rotation, up to sign
