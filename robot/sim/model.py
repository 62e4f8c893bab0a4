"""The MJCF of the simulated world, generated from one config so every size is in one place.

The physics values are DESIGN.md's findings on this machine (mujoco 4.0.1, CPU): a 25×25 flex
grid with bending plasticity (`yield`) so creases persist, self-collision on (`auto`: no
pierced triangles), the discrete integrator (implicit ones are refused for flex elasticity), a
ball finger on three slide joints with position actuators and a capped z force (a mocap ball
cannot drag cloth), contact bits that let the ball touch the cloth, and one explicit low-friction
ball–table pair so the finger rests on the table (never sinks into it) and slides off the cloth.
Table and ball carry `priority`, so a cloth–table contact uses the table's friction and a
cloth–ball contact the ball's (MuJoCo otherwise takes the larger of the two), while cloth on cloth
keeps the cloth's; all three share the stiff cloth contact, so the pressed cloth stays on the
table instead of in it, and the finger grips the top layer harder than the table holds it.
The world frame is the Panda's base frame: the table top is z = 0 and the cloth lies centred in
front of the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import TableGeometry
from .appearance import assets_xml


@dataclass(frozen=True)
class SimConfig:
    grid: int = 25
    cloth_size: float = 0.40
    cloth_mass: float = 0.05
    cloth_center: tuple[float, float] = (0.50, 0.0)
    vertex_radius: float = 0.003
    young: float = 8.7e5
    bending_yield: float = 0.001
    friction: float = 0.8  # cloth on cloth (cotton on cotton, 0.6–0.8)
    # Cloth on the table. Bare wood would be ~0.5, but MuJoCo's soft friction creeps: at 0.5 a crumpled
    # cloth relaxed by 0.010 rC in 5 s (the issue allows 0.005); 0.8 is a cotton or felt table cover.
    table_friction: float = 0.8
    selfcollide: str = "auto"
    # Direct (negative) contact stiffness and damping for every cloth contact: a trade-off at this
    # timestep. The 80 mg vertices make soft contacts give under the finger: at -4000 -4000 a press sat
    # the ball on the table through the cloth, squeezed 5 mm into it; at -4e5 -1.2e4 the press is held
    # but the contacts chatter and crumples creep flat (+0.03 rC in 7.5 s). -2e5 -3000 holds the ball
    # 4 mm above the table on a cloth squeezed 1.6 mm, and creeps ≤ 0.003 rC in 7.5 s.
    contact_solref: str = "-200000 -3000"
    contact_solimp: str = "0.95 0.99 0.0001"
    finger_radius: float = 0.02
    finger_friction: float = 1.2  # a rubber-tipped finger on cotton
    finger_table_friction: float = 0.1
    finger_mass: float = 0.5  # kg; soft contacts sink by ~F·(2·timestep)²/m: 0.1 kg sank 2.5 mm at 1 N
    # N·s/m on the finger's vertical slide, as an arm's impedance controller damps a fall: undamped, the
    # capped press dropped the ball off a collapsing 3–4 cm ridge onto the table at ~0.7 m/s and it
    # sank 2.2 mm into it (dev easy seed 5, random pushes); at 20 it lands at ≤ 0.15 m/s and sinks 0.8 mm.
    finger_z_damping: float = 20.0
    press_force: float = 3.0  # N: the Franka's default press (stiffness_z 300 N/m × press_depth 10 mm)
    # The finger-centre box (base frame, m) pushes must stay in: the Panda's tool-down reach at table
    # height (PandaReach, checked separately) is the real limit, so the box only bounds the table
    # beside it. That reach is an annulus about the base, about r 0.25–0.80 m at y = 0 but x ≥ 0.16 m
    # at y = ±0.2, so a box edge at x = 0.25 refused near-side pushes the arm reaches (the oracle's
    # on unseen seeds); along y it leaves 25 cm beside the cloth.
    workspace_lower: tuple[float, float, float] = (0.15, -0.45, 0.0)
    workspace_upper: tuple[float, float, float] = (0.80, 0.45, 0.45)
    camera_height: float = 0.75
    camera_fovy: float = 50.0
    image_size: int = 720
    timestep: float = 0.008
    home: tuple[float, float, float] = (0.50, 0.45, 0.30)

    @property
    def table(self) -> TableGeometry:
        return TableGeometry(
            table_z=0.0, cloth_thickness=2 * self.vertex_radius, finger_radius=self.finger_radius
        )

    @property
    def view_extent(self) -> float:
        """Side (m) of the square the top camera sees on the table, centred under it."""
        return 2 * self.camera_height * float(np.tan(np.radians(self.camera_fovy) / 2))

    @property
    def corner_vertices(self) -> tuple[int, int, int, int]:
        """Flex vertex indices of the corners; vertex ix·n + iy sits at grid column ix, row iy."""
        n = self.grid
        return 0, n - 1, n * (n - 1), n * n - 1

    def rest_positions(self) -> np.ndarray:
        """(n², 3) every vertex where the flat cloth lies as built (`rest_position` of each)."""
        return np.array([self.rest_position(v) for v in range(self.grid**2)])

    def rest_position(self, vertex: int) -> tuple[float, float, float]:
        """Where a vertex lies in the flat cloth as built."""
        n, spacing = self.grid, self.cloth_size / (self.grid - 1)
        ix, iy = divmod(vertex, n)
        return (
            self.cloth_center[0] - self.cloth_size / 2 + ix * spacing,
            self.cloth_center[1] - self.cloth_size / 2 + iy * spacing,
            self.vertex_radius + 0.001,
        )


def build_xml(config: SimConfig) -> str:
    n, spacing = config.grid, config.cloth_size / (config.grid - 1)
    cx, cy = config.cloth_center
    # One mocap "hand" per corner, built at the corner's rest position: a connect constraint ties
    # the body2 point that coincides with the anchor at build time, so anchor and vertex coincide.
    grasps = "\n".join(
        '    <body name="grasp_{}" mocap="true" pos="{:.6f} {:.6f} {:.6f}"/>'.format(
            i, *config.rest_position(v)
        )
        for i, v in enumerate(config.corner_vertices)
    )
    welds = "\n".join(
        f'    <connect name="grasp_{i}" body1="grasp_{i}" body2="cloth_{v}" anchor="0 0 0" active="false"/>'
        for i, v in enumerate(config.corner_vertices)
    )
    return f"""
<mujoco model="mword-cloth">
  <option timestep="{config.timestep}" integrator="discrete" solver="CG" tolerance="1e-6" iterations="100"
          cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="{config.image_size}" offheight="{config.image_size}"/>
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.15 0.15 0.15" diffuse="0.25 0.25 0.25" specular="0 0 0"/>
  </visual>
  <asset>
{assets_xml()}
    <material name="finger" rgba="0.85 0.85 0.82 1" specular="0.2"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="{cx} {cy} 1" dir="0.45 0.35 -1" castshadow="true"
           bulbradius="0.04" diffuse="0.65 0.65 0.65" specular="0.25 0.25 0.25"/>
    <geom name="table" type="plane" pos="{cx} {cy} 0" size="0.6 0.5 0.01" material="table_laminate"
          contype="1" conaffinity="1" friction="{config.table_friction}" priority="1"
          solref="{config.contact_solref}" solimp="{config.contact_solimp}"/>
    <camera name="top" pos="{cx} {cy} {config.camera_height}" fovy="{config.camera_fovy}"/>
    <body name="finger" gravcomp="1">
      <joint name="finger_x" type="slide" axis="1 0 0" range="-0.2 1.2" damping="0"/>
      <joint name="finger_y" type="slide" axis="0 1 0" range="-0.7 0.7"/>
      <joint name="finger_z" type="slide" axis="0 0 1" range="-0.1 0.6" damping="{config.finger_z_damping}"/>
      <geom name="ball" type="sphere" size="{config.finger_radius}" mass="{config.finger_mass}"
            material="finger"
            contype="2" conaffinity="2" condim="3" friction="{config.finger_friction}" priority="2"
            solref="{config.contact_solref}" solimp="{config.contact_solimp}"/>
    </body>
{grasps}
    <flexcomp name="cloth" type="grid" count="{n} {n} 1" spacing="{spacing:.6f} {spacing:.6f} 0.1"
              pos="{cx} {cy} {config.vertex_radius + 0.001}" dim="2" radius="{config.vertex_radius}"
              mass="{config.cloth_mass}" material="cloth">
      <elasticity young="{config.young}" poisson="0.2" thickness="3.5e-4" elastic2d="both" damping="0.01"
                  yield="0 {config.bending_yield}"/>
      <contact condim="3" friction="{config.friction}" solref="{config.contact_solref}"
               solimp="{config.contact_solimp}"
               contype="3" conaffinity="3" selfcollide="{config.selfcollide}"/>
    </flexcomp>
  </worldbody>
  <equality>
{welds}
  </equality>
  <contact>
    <pair geom1="ball" geom2="table" condim="3" solref="0.004 1" solimp="0.95 0.99 0.001"
          friction="{config.finger_table_friction} {config.finger_table_friction} 0.005 0.0001 0.0001"/>
  </contact>
  <actuator>
    <position name="drive_x" joint="finger_x" kp="3000" dampratio="1" ctrlrange="-0.2 1.2"/>
    <position name="drive_y" joint="finger_y" kp="3000" dampratio="1" ctrlrange="-0.7 0.7"/>
    <position name="drive_z" joint="finger_z" kp="2000" dampratio="1" ctrlrange="-0.1 0.6"
              forcerange="-{config.press_force} {config.press_force}"/>
  </actuator>
</mujoco>
"""
