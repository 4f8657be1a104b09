"""The thesis's design analyses (ch. III), reproducible for any geometry: link bending, actuator
torques, the needle-tip workspace, singularities and dexterity."""

from obr_pin.design.bending import CantileverDeflection, cantilever_deflection, link_bending_study
from obr_pin.design.cube import (
    CubeResult,
    FrontStepRow,
    cube_fits,
    cube_side_at,
    cube_surface,
    depth_bound,
    front_step_study,
    largest_reachable_cube,
    minimum_link_length,
)
from obr_pin.design.dexterity import RhombusMap, TipDexterity, rhombus_conditioning, tip_dexterity
from obr_pin.design.reachability import all_reachable, boundary_radii, reachable, sphere_directions
from obr_pin.design.torques import TorqueStudy, axis3_sweep_study, circle_study
from obr_pin.design.workspace import TipCloud, admissible_tips, largest_block, largest_cube, tip_cloud

__all__ = [
    "CantileverDeflection",
    "CubeResult",
    "FrontStepRow",
    "RhombusMap",
    "TipCloud",
    "TipDexterity",
    "TorqueStudy",
    "admissible_tips",
    "all_reachable",
    "axis3_sweep_study",
    "boundary_radii",
    "cantilever_deflection",
    "circle_study",
    "cube_fits",
    "cube_side_at",
    "cube_surface",
    "depth_bound",
    "front_step_study",
    "largest_block",
    "largest_cube",
    "largest_reachable_cube",
    "link_bending_study",
    "minimum_link_length",
    "reachable",
    "rhombus_conditioning",
    "sphere_directions",
    "tip_cloud",
    "tip_dexterity",
]
