<!-- Scene for the SLFM: floor, lights and cameras around models/slfm.xml (Menagerie style). -->
<mujoco model="slfm scene">
  <include file="slfm.xml"/>

  <statistic center="0.2 0 0" extent="0.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-30" offwidth="1920" offheight="1080"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             width="512" height="512" mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.06" material="grid"
          contype="0" conaffinity="0"/>
    <!-- Looking straight down on the plane of motion. -->
    <camera name="top" pos="0 0 1.6" xyaxes="1 0 0 0 1 0" fovy="60"/>
    <!-- Oblique (3/4) view from the front-right, aimed at the hub, far enough back that the
         whole disc the 0.5 m link sweeps fits a half-width (portrait) view. -->
    <camera name="perspective" pos="1.6 -1.6 1.3" xyaxes="0.707 0.707 0 -0.35 0.35 0.87"
            fovy="45"/>
  </worldbody>
</mujoco>
