<!-- The rig in a scene: floor, light and a camera. The rig itself is quarter_car.xml. -->
<mujoco model="quarter_car_scene">
  <include file="quarter_car.xml"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="90" elevation="-10"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="4 4" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="key_light" pos="0 -1.5 2.5" dir="0 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.05" material="grid" contype="0" conaffinity="0"/>
    <camera name="front" pos="0 -2.2 0.55" xyaxes="1 0 0 0 0 1"/>
  </worldbody>
</mujoco>
