<mujoco model="jaxzms_workcell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <visual><map znear="0.01"/></visual>
  <asset>
    <material name="bench" rgba="0.55 0.45 0.35 1"/>
    <material name="robot" rgba="0.7 0.75 0.8 1"/>
    <material name="camera" rgba="0.2 0.2 0.2 1"/>
    <material name="object" rgba="0.85 0.2 0.2 1"/>
    <mesh name="mesh_0" file="objects/mug.obj" inertia="shell"/>
  </asset>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" group="0" material="bench" contype="0" conaffinity="0" size="4 4 0.1"/>
    <geom name="bench" type="box" group="0" material="bench" contype="0" conaffinity="0" size="1 0.5 0.5" pos="0.5 0 0.5"/>
    <body name="base_link" pos="0 0 1">
      <site name="base_link" size="0.01"/>
      <geom name="base_link_geom" type="capsule" group="1" material="robot" contype="0" conaffinity="0" size="0.06" fromto="0 0 0.005 0 0 0.06"/>
      <body name="base" quat="0 0 0 1">
        <body name="shoulder_link" pos="0 0 0" quat="1 0 0 0">
<joint name="shoulder_pan_joint" type="hinge" axis="0 0 1" range="-6.2832 6.2832"/>
<geom name="shoulder_link_geom" type="capsule" group="1" material="robot" contype="0" conaffinity="0" size="0.06" fromto="0 0 0 0 0 0.089159"/>
<body name="upper_arm_link" pos="0 0 0.089159" quat="0.707106781 0.707106781 0 0">
<joint name="shoulder_lift_joint" type="hinge" axis="0 0 1" range="-6.2832 6.2832"/>
<geom name="upper_arm_link_geom" type="capsule" group="1" material="robot" contype="0" conaffinity="0" size="0.054" fromto="0 0 0 -0.425 0 0"/>
<body name="forearm_link" pos="-0.425 0 0" quat="1 0 0 0">
<joint name="elbow_joint" type="hinge" axis="0 0 1" range="-6.2832 6.2832"/>
<geom name="forearm_link_geom" type="capsule" group="1" material="robot" contype="0" conaffinity="0" size="0.045" fromto="0 0 0 -0.39225 0 0"/>
<body name="wrist_1_link" pos="-0.39225 0 0" quat="1 0 0 0">
<joint name="wrist_1_joint" type="hinge" axis="0 0 1" range="-6.2832 6.2832"/>
<geom name="wrist_1_link_geom" type="capsule" group="1" material="robot" contype="0" conaffinity="0" size="0.04" fromto="0 0 0 0 0 0.10915"/>
<body name="wrist_2_link" pos="0 0 0.10915" quat="0.707106781 0.707106781 0 0">
<joint name="wrist_2_joint" type="hinge" axis="0 0 1" range="-6.2832 6.2832"/>
<geom name="wrist_2_link_geom" type="capsule" group="1" material="robot" contype="0" conaffinity="0" size="0.04" fromto="0 0 0 0 0 0.09465"/>
<body name="wrist_3_link" pos="0 0 0.09465" quat="0.707106781 -0.707106781 0 0">
<joint name="wrist_3_joint" type="hinge" axis="0 0 1" range="-6.2832 6.2832"/>
<geom name="wrist_3_link_geom" type="capsule" group="1" material="robot" contype="0" conaffinity="0" size="0.035" fromto="0 0 0 0 0 0.0823"/>
<body name="tool0" pos="0 0 0.0823" quat="1 0 0 0">
<site name="tool0" size="0.005"/>
<body name="camera_link" pos="0 -0.07 0.01" quat="0.510397414 -0.489602586 -0.499891882 -0.499891882">
<geom name="d435_housing" type="box" group="3" material="camera" contype="0" conaffinity="0" size="0.0125 0.045 0.0125" pos="-0.013 0 0"/>
<body name="camera_depth_optical_frame" quat="0.5 -0.5 0.5 -0.5">
<site name="camera_depth_optical_frame" size="0.005"/>
<camera name="d435_depth" quat="0 1 0 0" fovy="58"/>
</body></body></body>
</body>
</body>
</body>
</body>
</body>
</body>
      </body>
    </body>
    <body name="object_0" pos="0.4 0.0 1.0" quat="1.0 0.0 0.0 0.0"><geom name="object_0_mug" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_0"/></body>
  </worldbody>
</mujoco>
