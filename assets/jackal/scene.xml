<!-- The Jackal on a plain floor: for viewing and for the robot's own tests. -->
<mujoco model="jackal scene">
  <include file="jackal.xml"/>

  <option timestep="0.01" integrator="implicitfast"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.55 0.55" rgb2="0.6 0.6 0.6"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="10 10" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0"
          group="0" friction="1 0.005 0.0001"/>
  </worldbody>
</mujoco>
