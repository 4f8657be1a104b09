"""Controllers for the robot and its simulation (anything with ``update(t, measured_theta,
reference) -> motor_torque``, see :class:`obr_pin.sim.Controller`)."""

from obr_pin.control.joint_pd import JointPD

__all__ = ["JointPD"]
