"""Tiny hand-written articulated objects for tests, the benchmark and CLI smoke runs.

They do not depend on the procedural generator, so the environment can be tested on its own.
Conventions shared with every object the environment loads: z up, the object's base at the
origin, its openable front facing -x (the camera sits on the -x side, see ``have.sim.camera``).

* ``cabinet``: a fixed body with an upper revolute door (hinge on the -y side, a handle box in
  the same link as the door panel) and a lower prismatic drawer whose handle is a separate link
  welded by a fixed joint (exercises ``URDF_MERGE_FIXED_LINKS``). The door link's frame is
  rotated and its inertial origin offset on purpose, so frame mistakes show up in the flow tests.
* ``cabinet_upper``: the same body, but the door's closed value is its UPPER limit (0) and it
  opens towards the lower limit (-1.4 rad).
"""

from __future__ import annotations

from pathlib import Path

from have.sim.objects import ArticulatedObject, JointInfo

_BODY = """
  <link name="base">
    <inertial><origin xyz="0 0 0.4"/><mass value="5"/>
      <inertia ixx="0.4" ixy="0" ixz="0" iyy="0.4" iyz="0" izz="0.3"/></inertial>
    <visual><origin xyz="0 0 0.4"/><geometry><box size="0.4 0.6 0.8"/></geometry></visual>
    <collision><origin xyz="0 0 0.4"/><geometry><box size="0.4 0.6 0.8"/></geometry></collision>
  </link>
"""

# The door link frame is the hinge line (x=-0.2, y=-0.3, z=0.6) rotated -90 deg about x, so that
# world +z is local -y and world +y is local +z: the panel spans local z in [0, 0.58].
_DOOR = """
  <joint name="door_hinge" type="revolute">
    <parent link="base"/><child link="door"/>
    <origin xyz="-0.2 -0.3 0.6" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 {axis_y} 0"/>
    <limit lower="{lower}" upper="{upper}" effort="100" velocity="10"/>
  </joint>
  <link name="door">
    <inertial><origin xyz="-0.01 0 0.28"/><mass value="1"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="-0.012 0 0.29"/><geometry><box size="0.02 0.38 0.58"/></geometry></visual>
    <collision><origin xyz="-0.012 0 0.29"/><geometry><box size="0.02 0.38 0.58"/></geometry></collision>
    <visual><origin xyz="-0.045 0 0.52"/><geometry><box size="0.03 0.12 0.03"/></geometry></visual>
    <collision><origin xyz="-0.045 0 0.52"/><geometry><box size="0.03 0.12 0.03"/></geometry></collision>
  </link>
"""

_DRAWER = """
  <joint name="drawer_slide" type="prismatic">
    <parent link="base"/><child link="drawer"/>
    <origin xyz="-0.2 0 0.2" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.3" effort="100" velocity="10"/>
  </joint>
  <link name="drawer">
    <inertial><origin xyz="0.15 0 0"/><mass value="1"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <visual><origin xyz="-0.01 0 0"/><geometry><box size="0.02 0.56 0.3"/></geometry></visual>
    <collision><origin xyz="-0.01 0 0"/><geometry><box size="0.02 0.56 0.3"/></geometry></collision>
    <visual><origin xyz="0.17 0 -0.1"/><geometry><box size="0.34 0.52 0.02"/></geometry></visual>
    <collision><origin xyz="0.17 0 -0.1"/><geometry><box size="0.34 0.52 0.02"/></geometry></collision>
  </link>
  <joint name="drawer_handle_weld" type="fixed">
    <parent link="drawer"/><child link="drawer_handle"/>
    <origin xyz="-0.04 0 0.05" rpy="0 0 0"/>
  </joint>
  <link name="drawer_handle">
    <inertial><mass value="0.1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><geometry><box size="0.03 0.2 0.03"/></geometry></visual>
    <collision><geometry><box size="0.03 0.2 0.03"/></geometry></collision>
  </link>
"""


def _write(path: Path, name: str, door_axis_y: int, lower: float, upper: float) -> None:
    door = _DOOR.format(axis_y=door_axis_y, lower=lower, upper=upper)
    text = f'<?xml version="1.0"?>\n<robot name="{name}">{_BODY}{door}{_DRAWER}</robot>\n'
    path.write_text(text)


def write_cabinet(directory: Path, closed_upper: bool = False) -> ArticulatedObject:
    """Write a test cabinet URDF into `directory` and describe it.

    closed_upper: False -> door closed at its lower limit 0, opening to +1.4 rad (axis local -y,
    so +q swings the free edge out towards -x). True -> door axis flipped, limits [-1.4, 0],
    closed at the UPPER limit 0 and open at -1.4.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    name = "cabinet_upper" if closed_upper else "cabinet"
    urdf = (directory / f"{name}.urdf").resolve()
    if closed_upper:
        _write(urdf, name, door_axis_y=1, lower=-1.4, upper=0.0)
        door = JointInfo("door_hinge", "door", "revolute", -1.4, 0.0, closed=0.0, open=-1.4)
    else:
        _write(urdf, name, door_axis_y=-1, lower=0.0, upper=1.4)
        door = JointInfo("door_hinge", "door", "revolute", 0.0, 1.4, closed=0.0, open=1.4)
    drawer = JointInfo("drawer_slide", "drawer", "prismatic", 0.0, 0.3, closed=0.0, open=0.3)
    return ArticulatedObject(
        id=name, category="storage", urdf=urdf, joints=(door, drawer), source="urdf"
    )
