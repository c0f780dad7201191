<!--
  mckibben-biped: a planar 6-DOF hydraulic lab biped on a planarizing boom.

  Every robot parameter is in this file, each with a comment; the actuation design
  values (moment arms, sizing torques, strain windows) are the <custom> numerics at
  the end and the tendon coefficients, and robot/model.py reads them by name.

  Frame: x forward, z up, legs swing in the x-z plane (hinge axes along y).
  The boom: lab bipeds of this kind (RABBIT, MABEL, ATRIAS) walk on a boom that only
  planarizes: it keeps the torso in the sagittal plane and leaves its pitch free. The root
  is slide x, slide z and hinge pitch (rooty, positive = torso leaning forward); the robot
  carries its own torso with its hips (robot/balance.py). `--boom-pitch locked` turns the
  pitch hinge into a stiff rotational spring-damper set at run time (robot/run.py), and the
  moment it supplies is logged. The boom's own mass and friction are neglected.

  Masses include the actuators: each thigh carries the hip and knee bundles' share and
  its valve block, each shank the ankle bundles. Total 39.0 kg; legs 0.84 m hip to ankle.
-->
<mujoco model="mckibben_biped">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 ms step, implicitfast for the joint damping; Newton solver, elliptic cones. -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81" cone="elliptic"/>
  <size nuserdata="0"/>

  <default>
    <joint damping="0.5" armature="0.01" limited="true"/>
    <!-- Legs never collide with each other. Feet (contype 2) and every other body part
         (contype 4) collide with the floor only, so a fall shows up as a contact. -->
    <geom contype="4" conaffinity="0" rgba="0.55 0.6 0.7 1" condim="3" friction="1.0 0.02 0.001"/>
    <default class="foot">
      <geom contype="2" conaffinity="1" rgba="0.25 0.25 0.3 1" solref="0.004 1" solimp="0.95 0.99 0.001"/>
    </default>
    <tendon rgba="0.9 0.3 0.2 1"/>
  </default>

  <!-- Looks only (viewers and video): a 0.5 m checker on the floor shows the robot's progress. -->
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.8" rgb2="0.72 0.72 0.68" width="256" height="256"/>
    <material name="floor_grid" texture="grid" texuniform="true" texrepeat="2 2"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.7 0.85" rgb2="0.95 0.95 0.95" width="256" height="256"/>
  </asset>

  <worldbody>
    <light pos="0 -2 3" dir="0 1 -1" directional="true"/>
    <geom name="floor" type="plane" size="50 2 0.1" pos="20 0 0" contype="1" conaffinity="6" rgba="0.85 0.85 0.8 1"
          material="floor_grid"/>

    <!-- Torso: 20 kg, hips 0.90 m above the floor when the legs are straight. -->
    <body name="torso" pos="0 0 0.90">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <!-- torso pitch about the hips (the torso origin): free; stiffness/damping set per run -->
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <inertial pos="0 0 0.20" mass="20.0" diaginertia="0.45 0.40 0.25"/>
      <geom name="torso_box" type="box" pos="0 0 0.20" size="0.10 0.14 0.20" rgba="0.3 0.45 0.7 1"/>
      <site name="torso_site" pos="0 0 0"/>
      <!-- Tracking camera for video (tools/video.py) and viewers: it keeps a fixed offset
           from the robot's centre of mass (3.2 m to its right, 0.25 m below the hips) and a
           fixed world orientation, looking along +y at the sagittal plane. -->
      <camera name="track" mode="trackcom" pos="0.0 -3.2 -0.25" xyaxes="1 0 0 0 0 1" fovy="40"/>

      <!-- Right leg (y = -0.09). Hip flexion positive (axis -y), knee flexion positive
           (axis +y), ankle dorsiflexion positive (axis -y). -->
      <body name="thigh_r" pos="0 -0.09 0">
        <joint name="hip_r" type="hinge" axis="0 -1 0" range="-0.9 1.3"/>
        <inertial pos="0 0 -0.18" mass="5.5" diaginertia="0.085 0.085 0.01"/>
        <geom name="thigh_r_geom" type="capsule" fromto="0 0 0 0 0 -0.42" size="0.04"/>
        <site name="hip_r_front" pos="0.06 0 -0.02"/>
        <site name="hip_r_back" pos="-0.06 0 -0.02"/>
        <site name="thigh_r_front" pos="0.05 0 -0.36"/>
        <site name="thigh_r_back" pos="-0.05 0 -0.36"/>
        <body name="shank_r" pos="0 0 -0.42">
          <joint name="knee_r" type="hinge" axis="0 1 0" range="0 2.0"/>
          <inertial pos="0 0 -0.17" mass="3.0" diaginertia="0.045 0.045 0.005"/>
          <geom name="shank_r_geom" type="capsule" fromto="0 0 0 0 0 -0.42" size="0.035"/>
          <site name="shank_r_front" pos="0.045 0 -0.06"/>
          <site name="shank_r_back" pos="-0.045 0 -0.06"/>
          <site name="shank_r_low_front" pos="0.04 0 -0.36"/>
          <site name="shank_r_low_back" pos="-0.04 0 -0.36"/>
          <body name="foot_r" pos="0 0 -0.42">
            <joint name="ankle_r" type="hinge" axis="0 -1 0" range="-0.8 0.8"/>
            <inertial pos="0.05 0 -0.04" mass="1.0" diaginertia="0.001 0.005 0.005"/>
            <geom name="foot_r_geom" class="foot" type="box" pos="0.06 0 -0.045" size="0.11 0.05 0.015"/>
            <site name="foot_r_heel" pos="-0.04 0 -0.03"/>
            <site name="foot_r_toe" pos="0.12 0 -0.03"/>
            <!-- touch zone around the sole: its sensor is the foot's normal ground force -->
            <site name="foot_r_sole" type="box" pos="0.06 0 -0.045" size="0.12 0.06 0.03" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>

      <!-- Left leg (y = +0.09), the mirror image in y. -->
      <body name="thigh_l" pos="0 0.09 0">
        <joint name="hip_l" type="hinge" axis="0 -1 0" range="-0.9 1.3"/>
        <inertial pos="0 0 -0.18" mass="5.5" diaginertia="0.085 0.085 0.01"/>
        <geom name="thigh_l_geom" type="capsule" fromto="0 0 0 0 0 -0.42" size="0.04"/>
        <site name="hip_l_front" pos="0.06 0 -0.02"/>
        <site name="hip_l_back" pos="-0.06 0 -0.02"/>
        <site name="thigh_l_front" pos="0.05 0 -0.36"/>
        <site name="thigh_l_back" pos="-0.05 0 -0.36"/>
        <body name="shank_l" pos="0 0 -0.42">
          <joint name="knee_l" type="hinge" axis="0 1 0" range="0 2.0"/>
          <inertial pos="0 0 -0.17" mass="3.0" diaginertia="0.045 0.045 0.005"/>
          <geom name="shank_l_geom" type="capsule" fromto="0 0 0 0 0 -0.42" size="0.035"/>
          <site name="shank_l_front" pos="0.045 0 -0.06"/>
          <site name="shank_l_back" pos="-0.045 0 -0.06"/>
          <site name="shank_l_low_front" pos="0.04 0 -0.36"/>
          <site name="shank_l_low_back" pos="-0.04 0 -0.36"/>
          <body name="foot_l" pos="0 0 -0.42">
            <joint name="ankle_l" type="hinge" axis="0 -1 0" range="-0.8 0.8"/>
            <inertial pos="0.05 0 -0.04" mass="1.0" diaginertia="0.001 0.005 0.005"/>
            <geom name="foot_l_geom" class="foot" type="box" pos="0.06 0 -0.045" size="0.11 0.05 0.015"/>
            <site name="foot_l_heel" pos="-0.04 0 -0.03"/>
            <site name="foot_l_toe" pos="0.12 0 -0.03"/>
            <!-- touch zone around the sole: its sensor is the foot's normal ground force -->
            <site name="foot_l_sole" type="box" pos="0.06 0 -0.045" size="0.12 0.06 0.03" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Muscle tendons: an antagonistic pair per joint. Fixed tendons, so the moment arm
       is constant and documented by the coefficient: flexor length = -r q, extensor
       length = +r q. Moment arms r: hip 0.05 m, knee 0.04 m, ankle 0.04 m (pulley radii
       of the joint's tendon drum). Muscle strain comes from the tendon length:
       eps = eps0 - L / l0 (robot/model.py). The sites above only draw the muscles. -->
  <tendon>
    <fixed name="hip_r_flexor"><joint joint="hip_r" coef="-0.05"/></fixed>
    <fixed name="hip_r_extensor"><joint joint="hip_r" coef="0.05"/></fixed>
    <fixed name="knee_r_flexor"><joint joint="knee_r" coef="-0.04"/></fixed>
    <fixed name="knee_r_extensor"><joint joint="knee_r" coef="0.04"/></fixed>
    <fixed name="ankle_r_flexor"><joint joint="ankle_r" coef="-0.04"/></fixed>
    <fixed name="ankle_r_extensor"><joint joint="ankle_r" coef="0.04"/></fixed>
    <fixed name="hip_l_flexor"><joint joint="hip_l" coef="-0.05"/></fixed>
    <fixed name="hip_l_extensor"><joint joint="hip_l" coef="0.05"/></fixed>
    <fixed name="knee_l_flexor"><joint joint="knee_l" coef="-0.04"/></fixed>
    <fixed name="knee_l_extensor"><joint joint="knee_l" coef="0.04"/></fixed>
    <fixed name="ankle_l_flexor"><joint joint="ankle_l" coef="-0.04"/></fixed>
    <fixed name="ankle_l_extensor"><joint joint="ankle_l" coef="0.04"/></fixed>
  </tendon>

  <!-- Actuators: the declaration of the robot's 18 actuators (name, transmission, gear),
       as plain force actuators (gain 1, no bias, no dynamics, no ctrl or force limits):
       the muscles on the tendons (gear 1), the cylinders on the joints with gear = the
       cylinder's crank radius, the same as the muscles' moment arm. The model the runs step
       has no MuJoCo actuator: robot/model.py reads each declaration's transmission and
       deletes them before compiling, and robot/binding.py's one control callback computes
       every actuator's length, velocity and force per step and hands the forces to MuJoCo as
       generalized forces in qfrc_applied (the same qacc, bit for bit, as these actuators
       with ctrl = force). robot/native_model.py turns the same declarations into native
       MuJoCo actuators. The pressure states (each bundle's manifold pressure, each
       cylinder's pressure difference, Pa) are integrated in the step
       (robot/layout.Buffers.PSTATE), not in MuJoCo's act. The scheme not in use produces
       no force. -->
  <actuator>
    <general name="hip_r_flexor" tendon="hip_r_flexor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="hip_r_extensor" tendon="hip_r_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="knee_r_flexor" tendon="knee_r_flexor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="knee_r_extensor" tendon="knee_r_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="ankle_r_flexor" tendon="ankle_r_flexor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="ankle_r_extensor" tendon="ankle_r_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="hip_l_flexor" tendon="hip_l_flexor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="hip_l_extensor" tendon="hip_l_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="knee_l_flexor" tendon="knee_l_flexor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="knee_l_extensor" tendon="knee_l_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="ankle_l_flexor" tendon="ankle_l_flexor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="ankle_l_extensor" tendon="ankle_l_extensor" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="hip_r_cylinder" joint="hip_r" gear="0.05" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="knee_r_cylinder" joint="knee_r" gear="0.04" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="ankle_r_cylinder" joint="ankle_r" gear="0.04" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="hip_l_cylinder" joint="hip_l" gear="0.05" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="knee_l_cylinder" joint="knee_l" gear="0.04" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
    <general name="ankle_l_cylinder" joint="ankle_l" gear="0.04" gaintype="fixed" gainprm="1" biastype="none" dyntype="none" ctrllimited="false" forcelimited="false"/>
  </actuator>

  <sensor>
    <!-- Normal ground force on each foot (N), logged by the control step for the
         recordings; the step sees the previous step's value (1 ms old). -->
    <touch name="foot_r_touch" site="foot_r_sole"/>
    <touch name="foot_l_touch" site="foot_l_sole"/>
  </sensor>

  <!-- The first pose of the default gait ("walk", phase 0, a right heel strike), lowered so
       that the lowest foot corner just touches the floor, standing still: what a viewer,
       MJX or dm_control shows first (mj_resetDataKeyframe). qpos order: rootx rootz rooty
       hip_r knee_r ankle_r hip_l knee_l ankle_l (m, m, rad x 7). Generated by
       robot/native_model.keyframe_qpos(); tests/test_native_model.py checks it matches. -->
  <keyframe>
    <key name="gait_start" qpos="0 -0.125135 0 0.790806 0.844686 0.0538796 0.267229 1.00894 0.741709"/>
  </keyframe>

  <!-- Actuation design values, read by name in robot/model.py.
       sizing_torque_<joint> (N m): the peak joint torque the actuators are sized for, from a
         run of the default gait with ideal torque motors, rounded up. The cylinder's area is
         margin * torque / (r p_supply); the equivalent muscle's blocked force is sized so
         that its capacity at supply pressure meets margin * torque / r at the joint's mid strain.
       strain_window_<joint> (-): muscle strain at the two ends of the joint's range; the flexor
         is at the low end at the joint's lower limit. -->
  <custom>
    <!-- hip: 130 N m (was 90, the peaks of the boom-held 0.8 m/s gait). A pitch-free torso is
         carried by the stance hip while the swing hip drives a faster swing: at 1.5 m/s with
         90 N m the swing hip lagged 5-14 deg, the toes hit the floor in mid-swing and the robot
         fell under every scheme; 130 N m walks 1.5 m/s. Bigger actuators cost the cylinders
         more flow at every speed (their area scales with this torque). -->
    <numeric name="sizing_torque_hip" data="130"/>
    <numeric name="sizing_torque_knee" data="110"/>
    <numeric name="sizing_torque_ankle" data="90"/>
    <numeric name="strain_window" data="0.01 0.24"/>
  </custom>
</mujoco>
