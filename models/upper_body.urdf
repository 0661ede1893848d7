<?xml version="1.0"?>
<!-- humanpred upper-body model: 17 DOF = 12 revolute + 5 prismatic (Kratzer et al., Humanoids 2018).
     Segment lengths from Winter (2009), "Biomechanics and Motor Control of Human Movement", 4th ed.,
     fig. 4.1 (fractions of body height H), with H = 1.75 m. Joint table: models/README.md.
     World = reach frame: z up, x forward, y left; q = 0 is standing, arms hanging, pelvis at origin. -->
<robot name="humanpred_upper_body">
  <material name="skin"><color rgba="0.93 0.76 0.64 1"/></material>
  <material name="shirt"><color rgba="0.25 0.45 0.75 1"/></material>
  <material name="right_arm"><color rgba="0.85 0.35 0.25 1"/></material>
  <material name="trousers"><color rgba="0.25 0.25 0.32 1"/></material>
  <material name="joint"><color rgba="0.15 0.15 0.15 1"/></material>
  <link name="world"/>
  <!-- pelvis translation (reach frame) -->
  <joint name="pelvis_tx" type="prismatic">
    <parent link="world"/>
    <child link="pelvis_tx_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
  <link name="pelvis_tx_link"/>
  <joint name="pelvis_ty" type="prismatic">
    <parent link="pelvis_tx_link"/>
    <child link="pelvis_ty_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
  <link name="pelvis_ty_link"/>
  <joint name="pelvis_tz" type="prismatic">
    <parent link="pelvis_ty_link"/>
    <child link="pelvis_tz_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="100" velocity="10"/>
  </joint>
  <link name="pelvis_tz_link"/>
  <!-- heading of the pelvis -->
  <joint name="pelvis_yaw" type="revolute">
    <parent link="pelvis_tz_link"/>
    <child link="pelvis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="100" velocity="10"/>
  </joint>
  <link name="pelvis">
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.16 0.3 0.16"/></geometry>
      <material name="trousers"/>
    </visual>
    <visual>
      <origin xyz="0 0.085 -0.43875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.8775"/></geometry>
      <material name="trousers"/>
    </visual>
    <visual>
      <origin xyz="0 -0.085 -0.43875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.8775"/></geometry>
      <material name="trousers"/>
    </visual>
  </link>
  <!-- lumbar joint (L5/S1 approx.): trunk relative to pelvis -->
  <joint name="torso_flexion" type="revolute">
    <parent link="pelvis"/>
    <child link="torso_flexion_link"/>
    <origin xyz="0 0 0.105" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.52" upper="1.57" effort="100" velocity="10"/>
  </joint>
  <link name="torso_flexion_link"/>
  <joint name="torso_lateral_bending" type="revolute">
    <parent link="torso_flexion_link"/>
    <child link="torso_lateral_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.61" upper="0.61" effort="100" velocity="10"/>
  </joint>
  <link name="torso_lateral_link"/>
  <joint name="torso_axial_rotation" type="revolute">
    <parent link="torso_lateral_link"/>
    <child link="torso"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.79" upper="0.79" effort="100" velocity="10"/>
  </joint>
  <link name="torso">
    <visual>
      <origin xyz="0 0 0.186875" rpy="0 0 0"/>
      <geometry><box size="0.2 0.3 0.37375"/></geometry>
      <material name="shirt"/>
    </visual>
    <visual>
      <origin xyz="0.01 0 0.30375" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.11" length="0.34"/></geometry>
      <material name="shirt"/>
    </visual>
  </link>
  <!-- thorax: suprasternal notch (IK target) -->
  <joint name="thorax_joint" type="fixed">
    <parent link="torso"/>
    <child link="thorax"/>
    <origin xyz="0.05 0 0.39375" rpy="0 0 0"/>
  </joint>
  <link name="thorax">
    <visual>
      <origin xyz="-0.02 0 0.105" rpy="0 0.188222 3.14159"/>
      <geometry><cylinder radius="0.05" length="0.17102"/></geometry>
      <material name="skin"/>
    </visual>
  </link>
  <joint name="neck_joint" type="fixed">
    <parent link="thorax"/>
    <child link="head"/>
    <origin xyz="-0.04 0 0.21" rpy="0 0 0"/>
  </joint>
  <link name="head">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
      <material name="skin"/>
    </visual>
  </link>
  <!-- right sterno-clavicular joint -->
  <joint name="clavicle_elevation_r" type="revolute">
    <parent link="thorax"/>
    <child link="clavicle_elevation_r_link"/>
    <origin xyz="0 -0.02 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.17" upper="0.7" effort="100" velocity="10"/>
  </joint>
  <link name="clavicle_elevation_r_link"/>
  <joint name="clavicle_protraction_r" type="revolute">
    <parent link="clavicle_elevation_r_link"/>
    <child link="clavicle_r"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.52" upper="0.52" effort="100" velocity="10"/>
  </joint>
  <link name="clavicle_r">
    <visual>
      <origin xyz="-0.025 -0.0901875 -0.00875" rpy="0 1.66402 -1.84121"/>
      <geometry><cylinder radius="0.03" length="0.187993"/></geometry>
      <material name="shirt"/>
    </visual>
  </link>
  <!-- right gleno-humeral joint (Euler sequence flexion, abduction, internal rotation) -->
  <joint name="shoulder_flexion_r" type="revolute">
    <parent link="clavicle_r"/>
    <child link="shoulder_flexion_r_link"/>
    <origin xyz="-0.05 -0.180375 -0.0175" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.05" upper="3.14" effort="100" velocity="10"/>
  </joint>
  <link name="shoulder_flexion_r_link"/>
  <joint name="shoulder_abduction_r" type="revolute">
    <parent link="shoulder_flexion_r_link"/>
    <child link="shoulder_abduction_r_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.87" upper="3" effort="100" velocity="10"/>
  </joint>
  <link name="shoulder_abduction_r_link"/>
  <joint name="shoulder_rotation_r" type="revolute">
    <parent link="shoulder_abduction_r_link"/>
    <child link="shoulder"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.57" upper="1.4" effort="100" velocity="10"/>
  </joint>
  <link name="shoulder">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
      <material name="right_arm"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.16275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.3255"/></geometry>
      <material name="right_arm"/>
    </visual>
  </link>
  <!-- upper-arm length offset (default shoulder-elbow 0.3255 m) -->
  <joint name="upper_arm_length_r" type="prismatic">
    <parent link="shoulder"/>
    <child link="upper_arm_r"/>
    <origin xyz="0 0 -0.3255" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.1" upper="0.1" effort="100" velocity="10"/>
  </joint>
  <link name="upper_arm_r"/>
  <joint name="elbow_flexion_r" type="revolute">
    <parent link="upper_arm_r"/>
    <child link="elbow"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.09" upper="2.62" effort="100" velocity="10"/>
  </joint>
  <link name="elbow">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="right_arm"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.12775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.2555"/></geometry>
      <material name="right_arm"/>
    </visual>
  </link>
  <!-- forearm pronation (+) / supination (-) from mid-position (palm facing the thigh) -->
  <joint name="pronation_r" type="revolute">
    <parent link="elbow"/>
    <child link="forearm_r"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.48" upper="1.48" effort="100" velocity="10"/>
  </joint>
  <link name="forearm_r"/>
  <!-- forearm length offset (default elbow-wrist 0.2555 m) -->
  <joint name="forearm_length_r" type="prismatic">
    <parent link="forearm_r"/>
    <child link="wrist"/>
    <origin xyz="0 0 -0.2555" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.1" upper="0.1" effort="100" velocity="10"/>
  </joint>
  <link name="wrist">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="skin"/>
    </visual>
  </link>
  <joint name="wrist_flexion_r" type="revolute">
    <parent link="wrist"/>
    <child link="hand"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.22" upper="1.4" effort="100" velocity="10"/>
  </joint>
  <link name="hand">
    <visual>
      <origin xyz="0 0 -0.08505" rpy="0 0 0"/>
      <geometry><box size="0.085 0.03 0.1701"/></geometry>
      <material name="skin"/>
    </visual>
  </link>
  <joint name="hand_tip_joint" type="fixed">
    <parent link="hand"/>
    <child link="hand_tip"/>
    <origin xyz="0 0 -0.189" rpy="0 0 0"/>
  </joint>
  <link name="hand_tip"/>
  <!-- left arm: fixed -->
  <joint name="clavicle_l_joint" type="fixed">
    <parent link="thorax"/>
    <child link="clavicle_l"/>
    <origin xyz="0 0.02 0" rpy="0 0 0"/>
  </joint>
  <link name="clavicle_l">
    <visual>
      <origin xyz="-0.025 0.0901875 -0.00875" rpy="0 1.66402 1.84121"/>
      <geometry><cylinder radius="0.03" length="0.187993"/></geometry>
      <material name="shirt"/>
    </visual>
  </link>
  <joint name="shoulder_l_joint" type="fixed">
    <parent link="clavicle_l"/>
    <child link="shoulder_l"/>
    <origin xyz="-0.05 0.180375 -0.0175" rpy="0 0 0"/>
  </joint>
  <link name="shoulder_l">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
      <material name="shirt"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.16275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.3255"/></geometry>
      <material name="shirt"/>
    </visual>
  </link>
  <joint name="elbow_l_joint" type="fixed">
    <parent link="shoulder_l"/>
    <child link="elbow_l"/>
    <origin xyz="0 0 -0.3255" rpy="0 0 0"/>
  </joint>
  <link name="elbow_l">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="shirt"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.12775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.2555"/></geometry>
      <material name="shirt"/>
    </visual>
  </link>
  <joint name="wrist_l_joint" type="fixed">
    <parent link="elbow_l"/>
    <child link="wrist_l"/>
    <origin xyz="0 0 -0.2555" rpy="0 0 0"/>
  </joint>
  <link name="wrist_l">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="skin"/>
    </visual>
  </link>
  <joint name="hand_l_joint" type="fixed">
    <parent link="wrist_l"/>
    <child link="hand_l"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="hand_l">
    <visual>
      <origin xyz="0 0 -0.08505" rpy="0 0 0"/>
      <geometry><box size="0.085 0.03 0.1701"/></geometry>
      <material name="skin"/>
    </visual>
  </link>
</robot>
