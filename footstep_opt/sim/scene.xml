<!-- Scene for the footstep_opt Digit v3 model: floor, light, tracking camera. -->
<mujoco model="digit_scene">
  <include file="digit.xml"/>

  <statistic center="0 0 0.8" extent="1.5"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-20" offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="256"
             height="256"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0 0 3.5" dir="0 0 -1" directional="true"/>
    <!-- floor: collides with every robot geom (robot geoms: contype 2, conaffinity 0) -->
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" contype="1"
          conaffinity="2" condim="3" friction="0.8 0.01 0.005"/>
    <camera name="track" pos="1.2 -3.0 1.2" xyaxes="0.93 0.37 0 -0.12 0.31 0.94"
            mode="trackcom"/>
  </worldbody>
</mujoco>
