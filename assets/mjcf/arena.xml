<!--
  The museum: a 4 m x 4 m floor with four walls, lights and two cameras.
  The interior spans x, y in [-2, 2] m; the wall faces are at +-2 m.
  Contact bits: bit 0 (1) = floor, for wheels and casters; bit 1 (2) = bodies, walls and chassis.
  Rendering is tuned for the CPU (no shadows, no multisampling); museum_mj.render can raise it.
-->
<mujoco model="museum">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.016" integrator="implicitfast" cone="pyramidal"/>

  <visual>
    <global offwidth="1920" offheight="1080" fovy="45"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <map znear="0.01" zfar="50"/>
  </visual>

  <asset>
    <texture name="floor_grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.82 0.80 0.76" rgb2="0.76 0.74 0.70"/>
    <material name="floor" texture="floor_grid" texrepeat="8 8" reflectance="0"/>
    <material name="wall" rgba="0.45 0.42 0.40 1"/>
  </asset>

  <default>
    <default class="wall">
      <geom type="box" material="wall" contype="2" conaffinity="0" friction="0.3 0.005 0.0001"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor"
          contype="1" conaffinity="0" friction="1.0 0.005 0.0001"/>
    <geom name="wall_north" class="wall" pos="0 2.025 0.075" size="2.05 0.025 0.075"/>
    <geom name="wall_south" class="wall" pos="0 -2.025 0.075" size="2.05 0.025 0.075"/>
    <geom name="wall_east" class="wall" pos="2.025 0 0.075" size="0.025 2.05 0.075"/>
    <geom name="wall_west" class="wall" pos="-2.025 0 0.075" size="0.025 2.05 0.075"/>
    <!-- Top-down view framing the whole museum (4.1 m visible at fovy 45 deg from 5.2 m). -->
    <camera name="overview" pos="0 0 5.2" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="perspective" pos="0 -4.6 3.6" xyaxes="1 0 0 0 0.62 0.78" fovy="45"/>
  </worldbody>
</mujoco>
