<mujoco model="hopper_sea">
  <compiler angle="radian"/>

  <option timestep="0.0001" gravity="0 0 -1" integrator="implicitfast">
    <flag energy="enable"/>
  </option>

  <worldbody>
    <geom name="floor" size="2 2 0.05" type="plane" condim="1" solref="0.001 5" solimp="0.99 0.99" rgba="0.8 0.8 0.8 1"/>
    <light name="sun" pos="0 -2 4" dir="0 0.371391 -0.928477"/>
    <body name="body">
      <joint name="y" type="slide"/>
      <geom name="body_geom" size="0.12 0.12 0.06" type="box" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1" mass="0.95"/>
      <body name="foot" pos="0 0 -1">
        <joint name="l" type="slide" range="0.5 1.15" ref="1" axis="0 0 -1" limited="true"/>
        <geom name="foot_geom" size="0.02" pos="0 0 0.02" condim="1" solref="0.001 5" solimp="0.99 0.99" rgba="0.9 0.3 0.2 1" mass="0.05"/>
      </body>
      <body name="motor">
        <joint name="u" type="slide" solreffriction="0.0002" range="-0.15 0.15" armature="2.94001" frictionloss="0.554706" axis="0 0 -1" limited="true"/>
        <geom name="motor_geom" size="0.03 0.03" type="cylinder" contype="0" conaffinity="0" rgba="0.3 0.8 0.3 1" mass="1e-09"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="spring" stiffness="1000" damping="2.82843" springlength="1">
      <joint joint="l" coef="1"/>
      <joint joint="u" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <general name="motor" joint="u" ctrlrange="-0.0157 0.0157" ctrllimited="true" gear="445.701"/>
  </actuator>
</mujoco>
