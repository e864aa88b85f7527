<!--
sonarsift built-in office/laboratory (static scene, no robot), after the paper's lab setting.

Written by `python -m sim.layout office > assets/office.xml` from sim.layout.office_layout();
edit that function, not this file (tests/sim/test_layout.py checks they agree).

Frame and units: metres, z up, yaw CCW about +z. The floor's lower-left corner is at the
origin: the map spans x in [0, 10], y in [0, 8]; the outer walls' outer faces lie on the border.
Walls: 0.1 m thick, 2.0 m tall, split into panels <= 1.5 m long (cube textures stretch one
image over each face, so short panels keep the texture detail ~1 cm at the cameras' range).

Plan (free interiors):
  corridor  x 0.10-9.90, y 3.25-4.75 (west-east)
  lab_a     x 0.10-3.45, y 0.10-3.15   door onto corridor x 2.2-3.2; door to office_b y 0.9-1.9
  office_b  x 3.55-6.45, y 0.10-3.15   door x 4.5-5.5
  office_c  x 6.55-9.90, y 0.10-3.15   door x 7.2-8.2; one cabinet turned 30 deg
  lab_d     x 0.10-5.45, y 4.85-7.90   door x 1.3-2.3; round pillar at (3.3, 6.4)
  office_e  x 5.55-9.90, y 4.85-7.90   door x 7.6-8.6; square pillar at (8.3, 6.3)
All doors are 1.0 m wide (robot 0.45 m).

Furniture, all cutting the sonar band z 0.15-0.25 m: desks are a 0.72-0.75 m top on a drawer
pedestal, a side panel and a modesty panel (those reach the floor; the knee space is open at
the front, as in a real desk); cabinets, bookshelves and the lab bench are solid blocks.

Textures: PNG images in textures/ made by assets/make_textures.py (seeded): blob posters,
plaster, brick, wood; the floor is a builtin checker with speckle. Every wall and furniture
face carries high-frequency detail for SIFT.

Classes: "collision" (group 0: renders and collides; every scene geom, the floor included,
uses it) and "visual" (group 2, no contacts: for decorations a user adds; unused here).

Custom numerics: survey_route (x y pairs through the corridor and every room via its door,
waypoints >= 0.4 m from obstacles), start (x y theta, in lab_a), goal (x y, in office_e).
-->
<mujoco model="sonarsift_office">
  <compiler angle="radian" texturedir="textures"/>

  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <quality shadowsize="0"/>
  </visual>

  <asset>
    <texture name="floor_tiles" type="2d" builtin="checker" width="256" height="256" rgb1="0.62 0.6 0.56" rgb2="0.5 0.48 0.45" mark="random" random="0.08" markrgb="0.3 0.3 0.3"/>
    <texture name="poster_a" type="cube" file="poster_a.png"/>
    <texture name="poster_b" type="cube" file="poster_b.png"/>
    <texture name="poster_c" type="cube" file="poster_c.png"/>
    <texture name="poster_d" type="cube" file="poster_d.png"/>
    <texture name="plaster_a" type="cube" file="plaster_a.png"/>
    <texture name="plaster_b" type="cube" file="plaster_b.png"/>
    <texture name="brick" type="cube" file="brick.png"/>
    <texture name="wood_a" type="cube" file="wood_a.png"/>
    <texture name="wood_b" type="cube" file="wood_b.png"/>
    <material name="floor" texture="floor_tiles" texuniform="true" texrepeat="1 1" reflectance="0"/>
    <material name="poster_a" texture="poster_a" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="poster_b" texture="poster_b" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="poster_c" texture="poster_c" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="poster_d" texture="poster_d" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="plaster_a" texture="plaster_a" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="plaster_b" texture="plaster_b" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="brick" texture="brick" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="wood_a" texture="wood_a" texuniform="false" specular="0.1" shininess="0.1"/>
    <material name="wood_b" texture="wood_b" texuniform="false" specular="0.1" shininess="0.1"/>
  </asset>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
    <default class="collision">
      <geom group="0" contype="1" conaffinity="1" condim="3" friction="0.8"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" directional="true" castshadow="false" pos="5 4 6" dir="0.3 0.2 -1" diffuse="0.55 0.55 0.55" specular="0 0 0"/>
    <geom name="floor" class="collision" type="plane" pos="5 4 0" size="5 4 0.05" material="floor"/>
    <geom name="wall_south_0" class="collision" type="box" pos="0.7143 0.05 1" size="0.7143 0.05 1" material="plaster_a"/>
    <geom name="wall_south_1" class="collision" type="box" pos="2.1429 0.05 1" size="0.7143 0.05 1" material="brick"/>
    <geom name="wall_south_2" class="collision" type="box" pos="3.5714 0.05 1" size="0.7143 0.05 1" material="plaster_b"/>
    <geom name="wall_south_3" class="collision" type="box" pos="5 0.05 1" size="0.7143 0.05 1" material="poster_a"/>
    <geom name="wall_south_4" class="collision" type="box" pos="6.4286 0.05 1" size="0.7143 0.05 1" material="plaster_a"/>
    <geom name="wall_south_5" class="collision" type="box" pos="7.8571 0.05 1" size="0.7143 0.05 1" material="poster_d"/>
    <geom name="wall_south_6" class="collision" type="box" pos="9.2857 0.05 1" size="0.7143 0.05 1" material="plaster_b"/>
    <geom name="wall_north_0" class="collision" type="box" pos="0.7143 7.95 1" size="0.7143 0.05 1" material="poster_a"/>
    <geom name="wall_north_1" class="collision" type="box" pos="2.1429 7.95 1" size="0.7143 0.05 1" material="plaster_a"/>
    <geom name="wall_north_2" class="collision" type="box" pos="3.5714 7.95 1" size="0.7143 0.05 1" material="poster_d"/>
    <geom name="wall_north_3" class="collision" type="box" pos="5 7.95 1" size="0.7143 0.05 1" material="plaster_b"/>
    <geom name="wall_north_4" class="collision" type="box" pos="6.4286 7.95 1" size="0.7143 0.05 1" material="poster_c"/>
    <geom name="wall_north_5" class="collision" type="box" pos="7.8571 7.95 1" size="0.7143 0.05 1" material="plaster_a"/>
    <geom name="wall_north_6" class="collision" type="box" pos="9.2857 7.95 1" size="0.7143 0.05 1" material="brick"/>
    <geom name="wall_west_0" class="collision" type="box" pos="0.05 0.75 1" size="0.05 0.65 1" material="poster_d"/>
    <geom name="wall_west_1" class="collision" type="box" pos="0.05 2.05 1" size="0.05 0.65 1" material="plaster_b"/>
    <geom name="wall_west_2" class="collision" type="box" pos="0.05 3.35 1" size="0.05 0.65 1" material="poster_c"/>
    <geom name="wall_west_3" class="collision" type="box" pos="0.05 4.65 1" size="0.05 0.65 1" material="plaster_a"/>
    <geom name="wall_west_4" class="collision" type="box" pos="0.05 5.95 1" size="0.05 0.65 1" material="brick"/>
    <geom name="wall_west_5" class="collision" type="box" pos="0.05 7.25 1" size="0.05 0.65 1" material="plaster_b"/>
    <geom name="wall_east_0" class="collision" type="box" pos="9.95 0.75 1" size="0.05 0.65 1" material="plaster_b"/>
    <geom name="wall_east_1" class="collision" type="box" pos="9.95 2.05 1" size="0.05 0.65 1" material="poster_a"/>
    <geom name="wall_east_2" class="collision" type="box" pos="9.95 3.35 1" size="0.05 0.65 1" material="plaster_a"/>
    <geom name="wall_east_3" class="collision" type="box" pos="9.95 4.65 1" size="0.05 0.65 1" material="poster_d"/>
    <geom name="wall_east_4" class="collision" type="box" pos="9.95 5.95 1" size="0.05 0.65 1" material="plaster_b"/>
    <geom name="wall_east_5" class="collision" type="box" pos="9.95 7.25 1" size="0.05 0.65 1" material="poster_c"/>
    <geom name="wall_corridor_s_0" class="collision" type="box" pos="0.625 3.2 1" size="0.525 0.05 1" material="brick"/>
    <geom name="wall_corridor_s_1" class="collision" type="box" pos="1.675 3.2 1" size="0.525 0.05 1" material="plaster_b"/>
    <geom name="wall_corridor_s_2" class="collision" type="box" pos="3.85 3.2 1" size="0.65 0.05 1" material="poster_a"/>
    <geom name="wall_corridor_s_3" class="collision" type="box" pos="5.925 3.2 1" size="0.425 0.05 1" material="plaster_a"/>
    <geom name="wall_corridor_s_4" class="collision" type="box" pos="6.775 3.2 1" size="0.425 0.05 1" material="poster_d"/>
    <geom name="wall_corridor_s_5" class="collision" type="box" pos="8.625 3.2 1" size="0.425 0.05 1" material="plaster_b"/>
    <geom name="wall_corridor_s_6" class="collision" type="box" pos="9.475 3.2 1" size="0.425 0.05 1" material="poster_c"/>
    <geom name="wall_corridor_n_0" class="collision" type="box" pos="0.7 4.8 1" size="0.6 0.05 1" material="plaster_a"/>
    <geom name="wall_corridor_n_1" class="collision" type="box" pos="2.9625 4.8 1" size="0.6625 0.05 1" material="poster_d"/>
    <geom name="wall_corridor_n_2" class="collision" type="box" pos="4.2875 4.8 1" size="0.6625 0.05 1" material="plaster_b"/>
    <geom name="wall_corridor_n_3" class="collision" type="box" pos="5.6125 4.8 1" size="0.6625 0.05 1" material="poster_c"/>
    <geom name="wall_corridor_n_4" class="collision" type="box" pos="6.9375 4.8 1" size="0.6625 0.05 1" material="plaster_a"/>
    <geom name="wall_corridor_n_5" class="collision" type="box" pos="9.25 4.8 1" size="0.65 0.05 1" material="brick"/>
    <geom name="wall_ab_0" class="collision" type="box" pos="3.5 0.5 1" size="0.05 0.4 1" material="plaster_b"/>
    <geom name="wall_ab_1" class="collision" type="box" pos="3.5 2.525 1" size="0.05 0.625 1" material="poster_c"/>
    <geom name="wall_bc_0" class="collision" type="box" pos="6.5 0.6083 1" size="0.05 0.5083 1" material="brick"/>
    <geom name="wall_bc_1" class="collision" type="box" pos="6.5 1.625 1" size="0.05 0.5083 1" material="plaster_b"/>
    <geom name="wall_bc_2" class="collision" type="box" pos="6.5 2.6417 1" size="0.05 0.5083 1" material="poster_a"/>
    <geom name="wall_de_0" class="collision" type="box" pos="5.5 5.3583 1" size="0.05 0.5083 1" material="poster_c"/>
    <geom name="wall_de_1" class="collision" type="box" pos="5.5 6.375 1" size="0.05 0.5083 1" material="plaster_a"/>
    <geom name="wall_de_2" class="collision" type="box" pos="5.5 7.3917 1" size="0.05 0.5083 1" material="brick"/>
    <geom name="desk_a1_top" class="collision" type="box" pos="0.9 0.45 0.735" size="0.7 0.35 0.015" material="wood_a"/>
    <geom name="desk_a1_pedestal" class="collision" type="box" pos="0.4 0.45 0.355" size="0.2 0.34 0.355" material="wood_b"/>
    <geom name="desk_a1_side" class="collision" type="box" pos="1.585 0.45 0.355" size="0.015 0.34 0.355" material="wood_a"/>
    <geom name="desk_a1_modesty" class="collision" type="box" pos="1.1 0.13 0.38" size="0.47 0.01 0.33" material="wood_a"/>
    <geom name="shelf_a1_body" class="collision" type="box" pos="0.275 2.3 0.95" size="0.175 0.6 0.95" material="poster_b"/>
    <geom name="cabinet_a1_body" class="collision" type="box" pos="1.2 2.925 0.55" size="0.45 0.225 0.55" material="wood_b"/>
    <geom name="desk_b1_top" class="collision" type="box" pos="5.3 0.45 0.735" size="0.7 0.35 0.015" material="wood_a"/>
    <geom name="desk_b1_pedestal" class="collision" type="box" pos="4.8 0.45 0.355" size="0.2 0.34 0.355" material="wood_b"/>
    <geom name="desk_b1_side" class="collision" type="box" pos="5.985 0.45 0.355" size="0.015 0.34 0.355" material="wood_a"/>
    <geom name="desk_b1_modesty" class="collision" type="box" pos="5.5 0.13 0.38" size="0.47 0.01 0.33" material="wood_a"/>
    <geom name="cabinet_b1_body" class="collision" type="box" pos="6.225 2.2 0.6" size="0.225 0.4 0.6" material="wood_a"/>
    <geom name="desk_c1_top" class="collision" type="box" pos="9.55 1.6 0.735" size="0.35 0.75 0.015" material="wood_a"/>
    <geom name="desk_c1_pedestal" class="collision" type="box" pos="9.55 1.05 0.355" size="0.34 0.2 0.355" material="wood_b"/>
    <geom name="desk_c1_side" class="collision" type="box" pos="9.55 2.335 0.355" size="0.34 0.015 0.355" material="wood_a"/>
    <geom name="desk_c1_modesty" class="collision" type="box" pos="9.87 1.8 0.38" size="0.01 0.52 0.33" material="wood_a"/>
    <geom name="shelf_c1_body" class="collision" type="box" pos="7.4 0.275 0.95" size="0.7 0.175 0.95" material="poster_c"/>
    <geom name="cabinet_c2_body" class="collision" type="box" pos="9.25 2.6 0.5" size="0.4 0.225 0.5" euler="0 0 0.5236" material="wood_b"/>
    <geom name="bench_d1_body" class="collision" type="box" pos="2 7.55 0.45" size="1 0.35 0.45" material="plaster_b"/>
    <geom name="desk_d1_top" class="collision" type="box" pos="5.1 7.2 0.735" size="0.35 0.7 0.015" material="wood_a"/>
    <geom name="desk_d1_pedestal" class="collision" type="box" pos="5.1 6.7 0.355" size="0.34 0.2 0.355" material="wood_b"/>
    <geom name="desk_d1_side" class="collision" type="box" pos="5.1 7.885 0.355" size="0.34 0.015 0.355" material="wood_a"/>
    <geom name="desk_d1_modesty" class="collision" type="box" pos="5.42 7.4 0.38" size="0.01 0.47 0.33" material="wood_a"/>
    <geom name="shelf_d1_body" class="collision" type="box" pos="0.275 6.1 0.9" size="0.175 0.5 0.9" material="poster_a"/>
    <geom name="cabinet_d1_body" class="collision" type="box" pos="4 5.075 0.6" size="0.45 0.225 0.6" material="wood_a"/>
    <geom name="desk_e1_top" class="collision" type="box" pos="7 7.55 0.735" size="0.8 0.35 0.015" material="wood_a"/>
    <geom name="desk_e1_pedestal" class="collision" type="box" pos="7.6 7.55 0.355" size="0.2 0.34 0.355" material="wood_b"/>
    <geom name="desk_e1_side" class="collision" type="box" pos="6.215 7.55 0.355" size="0.015 0.34 0.355" material="wood_a"/>
    <geom name="desk_e1_modesty" class="collision" type="box" pos="6.8 7.87 0.38" size="0.57 0.01 0.33" material="wood_a"/>
    <geom name="shelf_e1_body" class="collision" type="box" pos="9.725 5.8 0.95" size="0.175 0.6 0.95" material="poster_d"/>
    <geom name="pillar_e1" class="collision" type="box" pos="8.3 6.3 1" size="0.15 0.15 1" material="plaster_a"/>
    <geom name="pillar_d1" class="collision" type="cylinder" pos="3.3 6.4 1" size="0.18 1" material="poster_b"/>
  </worldbody>

  <custom>
    <numeric name="survey_route" data="0.7 4 1.8 4 1.8 5.6 2.4 5.8 4.2 5.8 4.2 7 3.4 7 2.4 6.6 1.8 5.6 1.8 4 2.7 4 2.7 2.5 2 1.6 2.7 1.4 4.3 1.4 5 1.9 5 4 7.7 4 7.7 2.4 8 1.3 7.7 2.4 7.7 4 8.1 4 8.1 5.6 7.2 6.4 6.3 5.8 8.9 5.6 8.1 5.6 8.1 4 9.3 4"/>
    <numeric name="start" data="1.5 1.8 1.5708"/>
    <numeric name="goal" data="7 6.4"/>
  </custom>
</mujoco>
