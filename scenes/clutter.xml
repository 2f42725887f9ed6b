<mujoco model="jaxzms_workcell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <visual><map znear="0.01"/></visual>
  <asset>
    <material name="bench" rgba="0.55 0.45 0.35 1"/>
    <material name="robot" rgba="0.7 0.75 0.8 1"/>
    <material name="camera" rgba="0.2 0.2 0.2 1"/>
    <material name="object" rgba="0.85 0.2 0.2 1"/>
    <mesh name="mesh_0" file="objects/disk.obj" inertia="shell"/>
<mesh name="mesh_1" file="objects/gear.obj" inertia="shell"/>
<mesh name="mesh_2" file="objects/gear.obj" inertia="shell"/>
<mesh name="mesh_3" file="objects/soda_can.obj" inertia="shell"/>
<mesh name="mesh_4" file="objects/mug.obj" inertia="shell"/>
<mesh name="mesh_5" file="objects/mug.obj" inertia="shell"/>
<mesh name="mesh_6" file="objects/cube.obj" inertia="shell"/>
<mesh name="mesh_7" file="objects/gear.obj" inertia="shell"/>
<mesh name="mesh_8" file="objects/soda_can.obj" inertia="shell"/>
<mesh name="mesh_9" file="objects/cube.obj" inertia="shell"/>
<mesh name="mesh_10" file="objects/soda_can.obj" inertia="shell"/>
<mesh name="mesh_11" file="objects/soda_can.obj" inertia="shell"/>
<mesh name="mesh_12" file="objects/cube.obj" inertia="shell"/>
<mesh name="mesh_13" file="objects/soda_can.obj" inertia="shell"/>
<mesh name="mesh_14" file="objects/cube.obj" inertia="shell"/>
  </asset>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1"/>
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
    <body name="object_0" pos="0.480936224 -0.275415466 1" quat="0.998652299 0 0 0.0518997707"><geom name="object_0_disk" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_0"/></body><body name="object_1" pos="0.675307731 0.288928424 1" quat="-0.328774997 0 0 0.944408281"><geom name="object_1_gear" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_1"/></body><body name="object_2" pos="0.676341054 -0.348082471 1" quat="-0.901324901 0 0 0.433143651"><geom name="object_2_gear" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_2"/></body><body name="object_3" pos="0.707619163 0.0304324798 1" quat="0.588517271 0 0 0.808484645"><geom name="object_3_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_3"/></body><body name="object_4" pos="0.611726139 0.0974050376 1" quat="-0.354606344 0 0 0.93501569"><geom name="object_4_mug" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_4"/></body><body name="object_5" pos="0.544875712 0.257749868 1" quat="-0.978609039 0 0 0.205728826"><geom name="object_5_mug" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_5"/></body><body name="object_6" pos="0.488952996 0.0521659417 1" quat="0.530858959 0 0 0.847460185"><geom name="object_6_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_6"/></body><body name="object_7" pos="0.485164679 -0.0758665735 1" quat="-0.941172378 0 0 0.337926847"><geom name="object_7_gear" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_7"/></body><body name="object_8" pos="0.436886689 0.276338918 1" quat="0.983120271 0 0 0.182960466"><geom name="object_8_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_8"/></body><body name="object_9" pos="0.677208845 -0.196439761 1" quat="0.986675058 0 0 0.162703193"><geom name="object_9_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_9"/></body><body name="object_10" pos="0.602172476 0.363400168 1" quat="-0.987163768 0 0 0.159711284"><geom name="object_10_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_10"/></body><body name="object_11" pos="0.367126004 0.112018893 1" quat="0.652193169 0 0 0.758052815"><geom name="object_11_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_11"/></body><body name="object_12" pos="0.754540187 0.20105864 1" quat="0.565048722 0 0 0.825057539"><geom name="object_12_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_12"/></body><body name="object_13" pos="0.33578212 0.200124146 1" quat="-0.997669808 0 0 0.0682272301"><geom name="object_13_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_13"/></body><body name="object_14" pos="0.640528473 -0.0289124353 1" quat="-0.0234651051 0 0 0.999724657"><geom name="object_14_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_14"/></body>
  </worldbody>
</mujoco>
