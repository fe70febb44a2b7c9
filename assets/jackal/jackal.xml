<!--
  Clearpath Jackal UGV, robot only (no floor, no light). SI units: metres, kilograms, seconds,
  radians. Numbers and their sources: README.md beside this file.
  base_link is the frame of body "jackal": x forward, y left, z up, 0.0635 m above the ground.
-->
<mujoco model="jackal">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="jackal">
      <!-- Visual geoms: no contacts, group 1. Collision geoms: group 3, hidden in the viewer. -->
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1" density="0"/>
      </default>
      <default class="collision">
        <!-- contype 2 (robot); conaffinity 1|4: collides with the arena (1) and pedestrians (4). -->
        <geom contype="2" conaffinity="5" group="3" density="0"/>
        <default class="wheel_collision">
          <!-- mu 0.5 as in the Gazebo model; small torsional and rolling friction keep the wheels
               from spinning in place on their contact point without resisting skid turns.
               solref 0.06 s (default 0.02) stands for tyre compliance: it spreads the load over all
               four wheels during skid turns (see README). -->
          <geom type="sphere" size="0.098" friction="0.5 0.002 0.0001" condim="3" solref="0.06 1"
                priority="1"/>
        </default>
      </default>
      <default class="wheel">
        <!-- armature: the motor rotor and gearbox inertia reflected to the wheel (not in the URDF;
             see README). It keeps the wheel servo and the skid contacts steady at a 10 ms step. -->
        <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.02" frictionloss="0.0"/>
      </default>
      <default class="wheel_motor">
        <!-- Velocity servo on the wheel: torque = kv (target - actual), limited to the motor's
             stall-free range. ctrlrange covers 2 m/s plus the turning share at 4 rad/s. -->
        <velocity kv="6.0" ctrlrange="-34 34" forcerange="-14 14"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="jackal_yellow" rgba="0.95 0.75 0.05 1"/>
    <material name="jackal_black" rgba="0.12 0.12 0.12 1"/>
    <material name="jackal_grey" rgba="0.45 0.45 0.45 1"/>
    <material name="sensor_blue" rgba="0.15 0.3 0.8 1"/>
  </asset>

  <worldbody>
    <body name="jackal" pos="0 0 0.0635" childclass="jackal">
      <freejoint name="root"/>
      <!-- Chassis inertial from the URDF (off-diagonal terms are under 1% and dropped). -->
      <inertial pos="0.012 0.002 0.067" mass="16.523" diaginertia="0.3136 0.3922 0.4485"/>
      <geom name="chassis" class="collision" type="box" size="0.21 0.155 0.092" pos="0 0 0.092"/>
      <geom name="chassis_visual" class="visual" type="box" size="0.21 0.155 0.092" pos="0 0 0.092"
            material="jackal_black"/>
      <geom name="top_plate" class="visual" type="box" size="0.2 0.15 0.004" pos="0 0 0.188"
            material="jackal_yellow"/>
      <geom name="bumper_front" class="visual" type="box" size="0.02 0.16 0.03" pos="0.23 0 0.06"
            material="jackal_yellow"/>
      <geom name="bumper_rear" class="visual" type="box" size="0.02 0.16 0.03" pos="-0.23 0 0.06"
            material="jackal_yellow"/>

      <!-- SICK LMS1xx on a front mount; scan plane 0.3965 m above the ground. -->
      <geom name="lidar_visual" class="visual" type="cylinder" size="0.05 0.06" pos="0.12 0 0.29"
            material="sensor_blue"/>
      <site name="lidar" pos="0.12 0 0.333" size="0.01" rgba="0 0 1 0.5"/>

      <!-- Camera mast: the D435 sits 1.00 m above the ground (0.9365 m above base_link) looking
           forward; with a 42 deg vertical field of view a 1.95 m person is whole from 2.55 m on. -->
      <geom name="mast" class="visual" type="cylinder" size="0.015 0.37" pos="-0.05 0 0.56"
            material="jackal_grey"/>
      <geom name="camera_visual" class="visual" type="box" size="0.0125 0.045 0.0125"
            pos="-0.04 0 0.9365" material="sensor_blue"/>
      <site name="camera" pos="-0.025 0 0.9365" size="0.01" rgba="0 0 1 0.5"/>
      <!-- MuJoCo cameras look along their -z with +y up: xyaxes maps camera x to -y (right),
           camera y to +z (up), so it looks along +x. -->
      <camera name="robot_camera" pos="-0.025 0 0.9365" xyaxes="0 -1 0 0 0 1" fovy="42"/>

      <site name="imu" pos="0.0 0 0.092" size="0.01" rgba="1 0 0 0.5"/>

      <body name="front_left_wheel" pos="0.131 0.187795 0.0345">
        <inertial pos="0 0 0" mass="0.477" diaginertia="0.0013 0.0024 0.0013"/>
        <joint name="front_left_wheel" class="wheel"/>
        <geom name="front_left_wheel" class="wheel_collision" zaxis="0 1 0"/>
        <geom class="visual" type="cylinder" size="0.098 0.02" zaxis="0 1 0" material="jackal_black"/>
      </body>
      <body name="front_right_wheel" pos="0.131 -0.187795 0.0345">
        <inertial pos="0 0 0" mass="0.477" diaginertia="0.0013 0.0024 0.0013"/>
        <joint name="front_right_wheel" class="wheel"/>
        <geom name="front_right_wheel" class="wheel_collision" zaxis="0 1 0"/>
        <geom class="visual" type="cylinder" size="0.098 0.02" zaxis="0 1 0" material="jackal_black"/>
      </body>
      <body name="rear_left_wheel" pos="-0.131 0.187795 0.0345">
        <inertial pos="0 0 0" mass="0.477" diaginertia="0.0013 0.0024 0.0013"/>
        <joint name="rear_left_wheel" class="wheel"/>
        <geom name="rear_left_wheel" class="wheel_collision" zaxis="0 1 0"/>
        <geom class="visual" type="cylinder" size="0.098 0.02" zaxis="0 1 0" material="jackal_black"/>
      </body>
      <body name="rear_right_wheel" pos="-0.131 -0.187795 0.0345">
        <inertial pos="0 0 0" mass="0.477" diaginertia="0.0013 0.0024 0.0013"/>
        <joint name="rear_right_wheel" class="wheel"/>
        <geom name="rear_right_wheel" class="wheel_collision" zaxis="0 1 0"/>
        <geom class="visual" type="cylinder" size="0.098 0.02" zaxis="0 1 0" material="jackal_black"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="front_left_wheel" joint="front_left_wheel" class="wheel_motor"/>
    <velocity name="front_right_wheel" joint="front_right_wheel" class="wheel_motor"/>
    <velocity name="rear_left_wheel" joint="rear_left_wheel" class="wheel_motor"/>
    <velocity name="rear_right_wheel" joint="rear_right_wheel" class="wheel_motor"/>
  </actuator>

  <sensor>
    <accelerometer name="imu_accel" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <framequat name="imu_orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.0635 1 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
