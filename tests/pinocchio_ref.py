"""Pinocchio models built from the same description, as an independent reference."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robocert.dynamics.description import SerialDescription


def _rx(alpha: float) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pinocchio_model(desc: SerialDescription) -> pin.Model:
    """Modified DH chain: joint placement Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d)."""
    model = pin.Model()
    model.gravity.linear = np.asarray(desc.gravity, dtype=float)
    parent = 0
    for i, link in enumerate(desc.links):
        rot = _rx(link.alpha) @ _rz(link.theta)
        trans = np.array([link.a, 0.0, 0.0]) + _rx(link.alpha) @ np.array([0.0, 0.0, link.d])
        placement = pin.SE3(rot, trans)
        if i == 0:
            placement = pin.SE3(desc.base_rotation, desc.base_position) * placement
        jmodel = pin.JointModelRZ() if link.revolute else pin.JointModelPZ()
        jid = model.addJoint(parent, jmodel, placement, f"j{i + 1}")
        body = pin.Inertia(link.mass, link.com, link.inertia)
        model.appendBodyToJoint(jid, body, pin.SE3.Identity())
        parent = jid
    model.armature = np.array([link.rotor_inertia for link in desc.links])
    return model
