<!--
  One differential-drive robot. Forward is +x, left is +y; the body origin is on the floor,
  midway between the two wheel contact points.

  Sizes, masses, friction, motor gain and speed limits are set from
  museum_mj.params.RobotSpec by museum_mj.world (the one documented place, with units);
  the values written here are those defaults, so that this file also loads on its own.
  Contact bits: wheels and casters touch only the floor (conaffinity 1); the chassis
  touches walls and other chassis (contype = conaffinity = 2).
-->
<mujoco model="robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="robot">
      <default class="wheel">
        <!-- A sphere touches the floor in one point, exactly half the track from the centre;
             the cylinder seen in videos is a visual geom. -->
        <geom type="sphere" size="0.03" contype="0" conaffinity="1" condim="3"
              friction="1.0 0.005 0.0001" mass="0.05" rgba="0.15 0.15 0.15 1" group="3"/>
        <joint type="hinge" axis="0 1 0" armature="0.001" damping="0.0001"/>
      </default>
      <default class="caster">
        <!-- condim 1 with priority over the floor: frictionless, so it does not bend turns
             (without priority a pair takes the larger condim, the floor's 3). -->
        <geom type="sphere" size="0.012" contype="0" conaffinity="1" condim="1" priority="1"
              mass="0.01"
              rgba="0.6 0.6 0.6 1"/>
      </default>
      <default class="collision">
        <geom contype="2" conaffinity="2" condim="3" friction="0.3 0.005 0.0001"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" mass="0"/>
      </default>
      <velocity kv="0.05" ctrlrange="-10 10" forcerange="-0.1 0.1"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" childclass="robot">
      <!-- Centre of mass on the axle, a frictionless caster front and rear: the chassis rests
           level and the motors' reaction torque does not pitch it. -->
      <geom name="chassis" class="collision" type="cylinder" size="0.065 0.02"
            pos="0 0 0.045" mass="0.5" rgba="0.2 0.4 0.8 1"/>
      <geom name="rear_caster" class="caster" pos="-0.045 0 0.012"/>
      <geom name="front_caster" class="caster" pos="0.045 0 0.012"/>
      <geom name="heading_marker" class="visual" type="box" size="0.02 0.008 0.004"
            pos="0.04 0 0.068" rgba="1 1 1 1"/>
      <geom name="weight_marker" class="visual" type="cylinder" size="0.03 0.006"
            pos="-0.01 0 0.071" rgba="1 1 1 1"/>
      <geom name="sensing_range" class="visual" type="cylinder" size="0.5 0.001"
            pos="0 0 0.003" rgba="0.2 0.4 0.8 0.12"/>
      <body name="left_wheel" pos="0 0.05 0.03">
        <joint name="left_wheel" class="wheel"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_wheel_visual" class="visual" type="cylinder" size="0.03 0.008"
              zaxis="0 1 0" rgba="0.15 0.15 0.15 1"/>
      </body>
      <body name="right_wheel" pos="0 -0.05 0.03">
        <joint name="right_wheel" class="wheel"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_wheel_visual" class="visual" type="cylinder" size="0.03 0.008"
              zaxis="0 1 0" rgba="0.15 0.15 0.15 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" joint="left_wheel" class="robot"/>
    <velocity name="right_wheel" joint="right_wheel" class="robot"/>
  </actuator>
</mujoco>
