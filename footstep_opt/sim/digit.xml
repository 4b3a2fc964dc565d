<!--
  Digit v3, serial-chain simplification written for footstep_opt.

  Numbers (masses, inertias, joint ranges, armatures, torque limits, foot box) are taken
  from the public Digit v3 description (see docs/loops.md); the geometry is ours:
  * no closed chains and no springs: each leg is hip roll (x), hip yaw (z), hip pitch (y),
    knee (y), ankle pitch (y), ankle roll (x); all axes are world-aligned at q = 0 with the
    legs straight down;
  * Digit's hip-pitch link is the "thigh" (0.42 m); knee + shin + tarsus + heel spring
    are lumped into the "shin" (0.44 m); toe-pitch, toe-roll, toe A/B outputs and rods into
    the foot (1.0 kg);
  * the arms are fixed bodies (3.59 kg each).
  Sign conventions: positive hip/knee/ankle pitch rotates about +y (knee bends with q > 0).
  Units: m, kg, rad (angles below in degrees, converted by the compiler), N m.
-->
<mujoco model="digit_v3_serial">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"
          iterations="50" solver="Newton" cone="pyramidal"/>

  <default>
    <default class="digit">
      <joint type="hinge" damping="0.5" frictionloss="0" limited="true"/>
      <geom contype="2" conaffinity="0" condim="3" friction="0.8 0.01 0.005"
            density="0" rgba="0.55 0.55 0.6 1" group="1"/>
      <site group="4" size="0.01"/>
      <motor ctrllimited="true" forcelimited="true" gear="1"/>
      <default class="hip_roll">
        <joint axis="1 0 0" range="-60 60" armature="0.1738"/>
        <motor ctrlrange="-113 113" forcerange="-113 113"/>
      </default>
      <default class="hip_yaw">
        <joint axis="0 0 1" range="-40 40" armature="0.0679"/>
        <motor ctrlrange="-79 79" forcerange="-79 79"/>
      </default>
      <default class="hip_pitch">
        <joint axis="0 1 0" range="-90 60" armature="0.1205"/>
        <motor ctrlrange="-217 217" forcerange="-217 217"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="0 138.4" armature="0.1205"/>
        <motor ctrlrange="-231 231" forcerange="-231 231"/>
      </default>
      <!-- ankle torque limit: the two 42 N m toe motors acting together -->
      <default class="ankle_pitch">
        <joint axis="0 1 0" range="-44 44" armature="0.0361"/>
        <motor ctrlrange="-84 84" forcerange="-84 84"/>
      </default>
      <default class="ankle_roll">
        <joint axis="1 0 0" range="-37 37" armature="0.0361"/>
        <motor ctrlrange="-84 84" forcerange="-84 84"/>
      </default>
      <default class="foot">
        <!-- half-sizes 0.1175 (x) by 0.04 (y) by 0.0115 (z) m -->
        <geom type="box" size="0.1175 0.04 0.0115" pos="0 0 -0.0385" friction="0.8 0.01 0.005"
              rgba="0.2 0.2 0.25 1" priority="1"/>
      </default>
      <default class="link">
        <geom type="capsule" size="0.04" rgba="0.55 0.55 0.6 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.95" childclass="digit">
      <freejoint name="root"/>
      <!-- torso/base: 15.03 kg, inertia in the (world-aligned) base frame -->
      <inertial pos="0.0016 0.0002 0.2593" mass="15.028"
                fullinertia="0.3759 0.3442 0.0987 -8.8e-05 0.0085 6.6e-05"/>
      <geom name="torso" type="box" size="0.0975 0.087 0.245" pos="0.008 0 0.21"
            rgba="0.35 0.35 0.4 1"/>
      <geom name="head" type="cylinder" size="0.05 0.0325" pos="0.02 0 0.49"/>
      <site name="imu" pos="0 0 0" size="0.02"/>
      <camera name="track_local" pos="0 -3 0.3" xyaxes="1 0 0 0 0 1" mode="trackcom"/>

      <!-- arms as fixed bodies, 3.59 kg each (shoulder roll/pitch/yaw + elbow) -->
      <body name="left_arm" pos="-0.001 0.12 0.4">
        <inertial pos="0.02 0.03 -0.15" mass="3.592" diaginertia="0.035 0.035 0.006"/>
        <geom name="left_upper_arm" type="capsule" fromto="0 0.03 0 0.02 0.04 -0.25" size="0.04"/>
        <geom name="left_forearm" type="capsule" fromto="0.02 0.04 -0.25 0.2 0.03 -0.3"
              size="0.025"/>
      </body>
      <body name="right_arm" pos="-0.001 -0.12 0.4">
        <inertial pos="0.02 -0.03 -0.15" mass="3.592" diaginertia="0.035 0.035 0.006"/>
        <geom name="right_upper_arm" type="capsule" fromto="0 -0.03 0 0.02 -0.04 -0.25"
              size="0.04"/>
        <geom name="right_forearm" type="capsule" fromto="0.02 -0.04 -0.25 0.2 -0.03 -0.3"
              size="0.025"/>
      </body>

      <!-- ===================== left leg ===================== -->
      <body name="left_hip_roll_link" pos="-0.001 0.091 0">
        <inertial pos="0 0 -0.02" mass="0.915" diaginertia="0.00115 0.00102 0.00077"/>
        <joint name="left_hip_roll" class="hip_roll"/>
        <body name="left_hip_yaw_link" pos="0 0 -0.05">
          <inertial pos="0 0 -0.03" mass="0.819" diaginertia="0.00193 0.00163 0.00077"/>
          <joint name="left_hip_yaw" class="hip_yaw"/>
          <body name="left_thigh" pos="0 0 -0.068">
            <!-- hip-pitch link 6.24 kg + achilles rod 0.18 kg -->
            <inertial pos="0 0 -0.08" mass="6.422" diaginertia="0.040 0.038 0.0116"/>
            <joint name="left_hip_pitch" class="hip_pitch"/>
            <geom name="left_thigh" class="link" fromto="0 0 0 0 0 -0.42" size="0.06"/>
            <body name="left_shin" pos="0 0 -0.42">
              <!-- knee 1.23 + shin 0.90 + tarsus 1.32 + heel spring 0.23 kg -->
              <inertial pos="0 0 -0.17" mass="3.676" diaginertia="0.055 0.055 0.004"/>
              <joint name="left_knee" class="knee"/>
              <geom name="left_shin" class="link" fromto="0 0 0 0 0 -0.44" size="0.035"/>
              <body name="left_ankle_link" pos="0 0 -0.44">
                <inertial pos="0 0 0" mass="0.044" diaginertia="5e-06 8e-06 4e-06"/>
                <joint name="left_ankle_pitch" class="ankle_pitch"/>
                <body name="left_foot">
                  <inertial pos="0 0 -0.03" mass="1.0" diaginertia="0.0006 0.0046 0.0051"/>
                  <joint name="left_ankle_roll" class="ankle_roll"/>
                  <geom name="left_foot" class="foot"/>
                  <site name="left_foot" pos="0 0 -0.05"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ===================== right leg ===================== -->
      <body name="right_hip_roll_link" pos="-0.001 -0.091 0">
        <inertial pos="0 0 -0.02" mass="0.915" diaginertia="0.00115 0.00102 0.00077"/>
        <joint name="right_hip_roll" class="hip_roll"/>
        <body name="right_hip_yaw_link" pos="0 0 -0.05">
          <inertial pos="0 0 -0.03" mass="0.819" diaginertia="0.00193 0.00163 0.00077"/>
          <joint name="right_hip_yaw" class="hip_yaw"/>
          <body name="right_thigh" pos="0 0 -0.068">
            <inertial pos="0 0 -0.08" mass="6.422" diaginertia="0.040 0.038 0.0116"/>
            <joint name="right_hip_pitch" class="hip_pitch"/>
            <geom name="right_thigh" class="link" fromto="0 0 0 0 0 -0.42" size="0.06"/>
            <body name="right_shin" pos="0 0 -0.42">
              <inertial pos="0 0 -0.17" mass="3.676" diaginertia="0.055 0.055 0.004"/>
              <joint name="right_knee" class="knee"/>
              <geom name="right_shin" class="link" fromto="0 0 0 0 0 -0.44" size="0.035"/>
              <body name="right_ankle_link" pos="0 0 -0.44">
                <inertial pos="0 0 0" mass="0.044" diaginertia="5e-06 8e-06 4e-06"/>
                <joint name="right_ankle_pitch" class="ankle_pitch"/>
                <body name="right_foot">
                  <inertial pos="0 0 -0.03" mass="1.0" diaginertia="0.0006 0.0046 0.0051"/>
                  <joint name="right_ankle_roll" class="ankle_roll"/>
                  <geom name="right_foot" class="foot"/>
                  <site name="right_foot" pos="0 0 -0.05"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Leg-leg collisions (robot geoms do not collide with each other through contype /
       conaffinity): every foot, shin and thigh against those of the other leg. Links of
       the same leg and the hips, which touch by design, are left out. A contact here is a
       fall ("fell: self-collision"). -->
  <contact>
    <pair geom1="left_foot" geom2="right_foot"/>
    <pair geom1="left_foot" geom2="right_shin"/>
    <pair geom1="left_foot" geom2="right_thigh"/>
    <pair geom1="left_shin" geom2="right_foot"/>
    <pair geom1="left_shin" geom2="right_shin"/>
    <pair geom1="left_shin" geom2="right_thigh"/>
    <pair geom1="left_thigh" geom2="right_foot"/>
    <pair geom1="left_thigh" geom2="right_shin"/>
    <pair geom1="left_thigh" geom2="right_thigh"/>
  </contact>

  <actuator>
    <motor name="left_hip_roll" joint="left_hip_roll" class="hip_roll"/>
    <motor name="left_hip_yaw" joint="left_hip_yaw" class="hip_yaw"/>
    <motor name="left_hip_pitch" joint="left_hip_pitch" class="hip_pitch"/>
    <motor name="left_knee" joint="left_knee" class="knee"/>
    <motor name="left_ankle_pitch" joint="left_ankle_pitch" class="ankle_pitch"/>
    <motor name="left_ankle_roll" joint="left_ankle_roll" class="ankle_roll"/>
    <motor name="right_hip_roll" joint="right_hip_roll" class="hip_roll"/>
    <motor name="right_hip_yaw" joint="right_hip_yaw" class="hip_yaw"/>
    <motor name="right_hip_pitch" joint="right_hip_pitch" class="hip_pitch"/>
    <motor name="right_knee" joint="right_knee" class="knee"/>
    <motor name="right_ankle_pitch" joint="right_ankle_pitch" class="ankle_pitch"/>
    <motor name="right_ankle_roll" joint="right_ankle_roll" class="ankle_roll"/>
  </actuator>
</mujoco>
