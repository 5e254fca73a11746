<?xml version="1.0"?>
<!--
  The built-in two-link twin (jointscope.sim.arm, thesis section 4.2, Fig. 4.13) as a URDF,
  for the generic serial twin (jointscope.sim.urdf / serial). Values from ArmParams'
  defaults in src/jointscope/sim/arm.py:

  link1  Link(0.7 m, 2.0 kg/m)        beam 1.4 kg, uniform over 0..0.7 m
         ElbowDrive.housing_mass 0.8 kg at the tip (0.7 m), housing_inertia 0.004 kg m^2,
         rotor_inertia 4e-5 kg m^2 (the rotor turning with link 1; its spin relative to
         the housing is the drive's motor inertia, twin-2link.drives.toml)
         -> m = 2.2 kg, centre of mass 0.477273 m,
            I_zz(origin) = 1.4*0.7^2/3 + 0.8*0.7^2 + 0.004 + 4e-5 = 0.624707 kg m^2,
            I_zz(com) = 0.624707 - 2.2*0.477273^2 = 0.12357 kg m^2
  link2  Link(0.6 m, 1.0 kg/m)        beam 0.6 kg, uniform over 0..0.6 m
         ArmParams.payload 0.2 kg at the tip (0.6 m), ElbowDrive.hub_inertia 0.002 kg m^2
         -> m = 0.8 kg, centre of mass 0.375 m,
            I_zz(origin) = 0.6*0.6^2/3 + 0.2*0.6^2 + 0.002 = 0.146 kg m^2,
            I_zz(com) = 0.146 - 0.8*0.375^2 = 0.0335 kg m^2
  ShoulderDrive.inertia (0.08 kg m^2, hub and direct-drive rotor) is the shoulder drive's
  motor inertia (gear ratio 1), not part of link1.

  The twin's links are flexible (EI 100 and 20 N m^2, three assumed modes each); a URDF's
  links are rigid bodies. The arm moves in the horizontal plane: both joint axes are
  vertical (z), so gravity (-z) loads no joint and tilts no sensor, as in the twin, which
  has no gravity. Slender beams: I_xx (about the link's own axis) is negligible, 1e-6.
  Limits: the shoulder's torque limit 60 N m; the elbow's 24 V amplifier limit stalls the
  motor at K_i*24/R*N = 0.05*12*20 = 12 N m at the joint.
-->
<robot name="twin-2link">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="60" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.477272727 0 0" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.123570303" iyz="0" izz="0.123570303"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.7 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.61799" upper="2.61799" effort="12" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.375 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.0335" iyz="0" izz="0.0335"/>
    </inertial>
  </link>
</robot>
