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
<mesh name="mesh_2" file="objects/soda_can.obj" inertia="shell"/>
<mesh name="mesh_3" file="objects/mug.obj" inertia="shell"/>
<mesh name="mesh_4" file="objects/cube.obj" inertia="shell"/>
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
    <body name="object_0" pos="0.4809362243640584 -0.2754154664470818 1.0" quat="0.9986522987537526 0.0 0.0 0.05189977065311195"><geom name="object_0_disk" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_0"/></body><body name="object_1" pos="0.6753077310294074 0.2889284236414545 1.0" quat="-0.3287749966526172 0.0 0.0 0.9444082811877877"><geom name="object_1_gear" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_1"/></body><body name="object_2" pos="0.6763410539908985 -0.3480824710619341 1.0" quat="-0.9013249011918013 0.0 0.0 0.4331436511038684"><geom name="object_2_gear" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_1"/></body><body name="object_3" pos="0.7076191631138395 0.030432479816395908 1.0" quat="0.5885172709639707 0.0 0.0 0.8084846453564349"><geom name="object_3_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_2"/></body><body name="object_4" pos="0.611726139044994 0.09740503764164221 1.0" quat="-0.3546063442962934 0.0 0.0 0.9350156900206641"><geom name="object_4_mug" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_3"/></body><body name="object_5" pos="0.5448757121784631 0.2577498679081365 1.0" quat="-0.9786090385362796 0.0 0.0 0.20572882562999908"><geom name="object_5_mug" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_3"/></body><body name="object_6" pos="0.48895299642696666 0.052165941747194744 1.0" quat="0.530858958879388 0.0 0.0 0.8474601853641811"><geom name="object_6_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_4"/></body><body name="object_7" pos="0.4851646788763305 -0.07586657347337039 1.0" quat="-0.9411723784126392 0.0 0.0 0.3379268472807329"><geom name="object_7_gear" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_1"/></body><body name="object_8" pos="0.4368866893168214 0.276338918307381 1.0" quat="0.9831202714055802 0.0 0.0 0.18296046554219916"><geom name="object_8_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_2"/></body><body name="object_9" pos="0.677208845048617 -0.19643976074640707 1.0" quat="0.9866750584386363 0.0 0.0 0.1627031931312767"><geom name="object_9_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_4"/></body><body name="object_10" pos="0.6021724762524492 0.3634001679695432 1.0" quat="-0.9871637684738775 0.0 0.0 0.15971128392337441"><geom name="object_10_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_2"/></body><body name="object_11" pos="0.3671260036966673 0.1120188934659806 1.0" quat="0.6521931692274409 0.0 0.0 0.7580528147913355"><geom name="object_11_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_2"/></body><body name="object_12" pos="0.7545401870859358 0.20105863961944487 1.0" quat="0.565048721860844 0.0 0.0 0.8250575385531767"><geom name="object_12_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_4"/></body><body name="object_13" pos="0.3357821199218041 0.20012414645297072 1.0" quat="-0.9976698076384496 0.0 0.0 0.06822723009663403"><geom name="object_13_soda_can" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_2"/></body><body name="object_14" pos="0.6405284734998683 -0.028912435326557684 1.0" quat="-0.02346510511818555 0.0 0.0 0.9997246565138785"><geom name="object_14_cube" type="mesh" group="2" material="object" contype="0" conaffinity="0" mesh="mesh_4"/></body>
  </worldbody>
</mujoco>
