"""Where the UR5 description lives: one URDF for MuJoCo and Pinocchio alike.

The arm is ``ur5_robot.urdf`` of the ``example-robot-data`` package with its
STL collision meshes. Both simulators read this one file, so the MuJoCo arm
and the Pinocchio arm cannot disagree about link lengths or joint axes; the
screwdriver tip offset below is the one number they share on top of it.
"""

from __future__ import annotations

import sysconfig
from pathlib import Path

PACKAGE_PREFIX = "package://"
# example-robot-data installs as a cmeel package: its share/ tree is the ROS package root.
PKG_ROOT = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
UR_DESCRIPTION = PKG_ROOT / "example-robot-data" / "robots" / "ur_description"
URDF = UR_DESCRIPTION / "urdf" / "ur5_robot.urdf"
MESH_DIR = UR_DESCRIPTION / "meshes" / "ur5" / "collision"

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
LINK_NAMES: tuple[str, ...] = (
    "base_link",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
    "tool0",
)
FLANGE = "tool0"

# The screwdriver on the flange: a 0.10 m housing and a 0.06 m bit along tool0's z axis.
# Its tip is the TCP, TOOL_TIP_OFFSET metres out of the flange along tool0 z.
TOOL_HOUSING_LENGTH = 0.10
TOOL_HOUSING_RADIUS = 0.03
TOOL_BIT_LENGTH = 0.06
TOOL_BIT_RADIUS = 0.004
TOOL_TIP_OFFSET = TOOL_HOUSING_LENGTH + TOOL_BIT_LENGTH

# Elbow up, wrist down, screwdriver pointing at the table, clear of it.
HOME_Q: tuple[float, ...] = (-0.5, -1.75, 1.75, -1.57, -1.57, 0.0)


def resolve_package_path(uri: str) -> Path:
    """Map a ``package://`` URI of the URDF to a file on disk."""
    if uri.startswith(PACKAGE_PREFIX):
        return PKG_ROOT / uri[len(PACKAGE_PREFIX):]
    return Path(uri)


def check_installed() -> None:
    """Raise a clear error when the description package is missing."""
    if not URDF.is_file():
        raise FileNotFoundError(
            f"UR5 description not found at {URDF}: install it with `pip install example-robot-data`"
        )
