"""The xacro description: documented arguments, presets, validation, and that URDF parsers load it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

import obr_pin
from obr_pin import description, parameters, presets
from obr_pin.errors import ParameterError

PROVENANCE_TAGS = ("thesis", "datasheet", "SABiR", "chosen", "handbook", "ISO")


def test_every_argument_documents_unit_and_provenance() -> None:
    specs = description.argument_specs()
    assert len(specs) > 40
    for spec in specs.values():
        assert spec.unit, spec.name
        assert any(tag in spec.doc for tag in PROVENANCE_TAGS), f"{spec.name}: no provenance in {spec.doc!r}"
    assert "l_f" in description.describe()


@pytest.mark.parametrize("build", ["full", "front", "back"])
def test_expanded_urdf_loads_in_pinocchio_and_yourdfpy(build: str, tmp_path) -> None:
    urdf = description.expand(description.resolve_arguments({"build": build}))
    model = pin.buildModelFromXML(urdf)
    path = tmp_path / "obr.urdf"
    path.write_text(urdf)
    parsed = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    movable = [j.name for j in parsed.robot.joints if j.type != "fixed"]
    assert sorted(movable) == sorted(model.names[1:])
    expected_nv = {"full": 15, "front": 4, "back": 5}[build]
    assert model.nv == expected_nv
    # same total mass from both parsers
    urdf_mass = sum(link.inertial.mass for link in parsed.robot.links if link.inertial is not None)
    data = model.createData()
    pin.computeTotalMass(model, data)
    assert data.mass[0] == pytest.approx(urdf_mass, rel=1e-12)


def test_stage_transform_default_is_the_reorthonormalised_eq14() -> None:
    expected = parameters.stage_transform_from_thesis()
    np.testing.assert_allclose(expected.rotation @ expected.rotation.T, np.eye(3), atol=1e-15)
    arguments = parameters.stage_transform_to_arguments(expected)
    specs = description.argument_specs()
    for name, value in arguments.items():
        # the xacro defaults are printed to 15 significant digits
        assert float(specs[name].default) == pytest.approx(value, rel=1e-12, abs=1e-15), name
    # the printed matrix differs from its projection by the print's rounding only (< 1.2e-3)
    printed = parameters.STAGE_TRANSFORM_THESIS_MM[:3, :3].copy()
    printed[2, 1] *= -1
    assert np.max(np.abs(printed - expected.rotation)) < 1.2e-3
    # the as-printed reading drops the 0.275 deg tilt about x that the lost-minus reading keeps
    as_printed = parameters.stage_transform_from_thesis(reading="as_printed")
    tilt = np.rad2deg(pin.log3(as_printed.rotation.T @ expected.rotation))
    assert abs(tilt[0]) == pytest.approx(0.275, abs=0.001)


def test_robot_params_use_thesis_names_in_si(robot: obr_pin.Robot) -> None:
    p = robot.params
    assert (p.l_f, p.l_b) == (0.2, 0.2)
    assert p.theta_g == pytest.approx(np.pi / 4)
    assert isinstance(p.transform_front_to_back, pin.SE3)
    np.testing.assert_allclose(p.transform_front_to_back.translation, [-0.00126, -0.051, 0.246])
    np.testing.assert_allclose(p.gear_ratio, [0.0923, 0.0923, 0.08, 0.0923, 0.0923])


def test_gravity_is_minus_y_of_the_back_base(robot: obr_pin.Robot) -> None:
    np.testing.assert_array_equal(robot.model.gravity.linear, [0.0, -9.81, 0.0])


def test_rotor_inertia_is_armature_on_the_actuated_joints_only(robot: obr_pin.Robot) -> None:
    armature = np.array(robot.model.armature)
    for axis, name in enumerate(obr_pin.parameters.AXIS_NAMES):
        index = robot.model.joints[robot.model.getJointId(name)].idx_v
        expected = robot.params.rotor_inertia[axis] / robot.params.gear_ratio[axis] ** 2
        assert armature[index] == pytest.approx(expected)
        armature[index] = 0.0
    assert not np.any(armature)


def test_inertias_are_physical(robot: obr_pin.Robot) -> None:
    for inertia, name in zip(robot.model.inertias[1:], robot.model.names[1:], strict=True):
        if inertia.mass == 0.0:
            assert name == "needle_slide"  # the slide carriage is virtual; the needle carries the mass
            continue
        eigenvalues = np.linalg.eigvalsh(inertia.inertia)
        assert np.all(eigenvalues >= -1e-15), name
        # triangle inequality of principal moments (a rigid body's inertia)
        a, b, c = eigenvalues
        assert a + b >= c - 1e-15, name


def test_link_mass_follows_thesis_material_and_thickness(robot: obr_pin.Robot) -> None:
    link = robot.model.inertias[robot.model.getJointId("front_passive4")]  # link 4 + bracket
    bar = 2700.0 * (0.2 + 0.02) * 0.02 * 0.004
    bracket = 2700.0 * robot.params.l_fg * 0.012 * 0.004
    assert link.mass == pytest.approx(bar + bracket)


def test_unknown_or_malformed_parameters_are_rejected() -> None:
    with pytest.raises(ParameterError, match="did you mean l_f"):
        obr_pin.load(l_ff=0.2)
    with pytest.raises(ParameterError, match="must be a number"):
        obr_pin.load(l_f="long")
    with pytest.raises(ParameterError, match="finite"):
        obr_pin.load(l_n=float("nan"))
    with pytest.raises(ParameterError, match="positive"):
        obr_pin.load(l_b=-0.2)
    with pytest.raises(ParameterError, match="below"):
        obr_pin.load(theta3_min=1.0, theta3_max=0.5)
    with pytest.raises(ParameterError, match="unknown preset"):
        obr_pin.load("sabre")
    with pytest.raises(ParameterError, match="build"):
        obr_pin.load(build="middle")
    with pytest.raises(ParameterError, match="gimbal locks"):
        obr_pin.load(gimbal_limit=-1.0)
    with pytest.raises(ParameterError, match="theta_g"):
        obr_pin.load(theta_g=10.0)
    with pytest.raises(ParameterError, match="boolean"):
        obr_pin.load(l_f=True)
    with pytest.raises(ParameterError, match="rotor_as_armature"):
        obr_pin.load(rotor_as_armature="no")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="end-effector singularity"):
        obr_pin.load(opening_min=np.deg2rad(12.0))  # the back rhombus's is at 12.8 deg


def test_sabir_preset_uses_its_mount_matrix() -> None:
    overrides = presets.preset_overrides("sabir")
    rotation = pin.rpy.rpyToMatrix(overrides["stage_roll"], overrides["stage_pitch"], overrides["stage_yaw"])
    # SABiR's matrix is printed to 8 digits
    np.testing.assert_allclose(rotation, presets.SABIR_MOUNT_MM[:3, :3], atol=2e-8)


def test_parameters_are_read_only(robot: obr_pin.Robot) -> None:
    with pytest.raises(ValueError, match="read-only"):
        robot.params.gear_ratio[0] = 1.0
    with pytest.raises(TypeError):
        robot.params.arguments["l_f"] = "1.0"  # type: ignore[index]


def test_expansions_are_remembered_per_argument_set() -> None:
    """``expand`` remembers its result per argument set: the same arguments give the same text
    without a new expansion, a changed argument its own text (the cache key holds every argument)."""
    arguments = description.resolve_arguments({})
    first = description.expand(arguments)
    assert description.expand(dict(reversed(list(arguments.items())))) is first  # order does not matter
    longer = description.resolve_arguments({"l_f": float(arguments["l_f"]) * 1.01})
    assert description.expand(longer) != first
