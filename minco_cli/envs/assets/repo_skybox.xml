<!-- Skybox of the authors' Distracted DMC: dm-control's blue gradient with its random star marks
     drawn black instead of white, so that every skybox pixel satisfies the blue-dominance mask. -->
<mujoco>
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" width="800" height="800"
             rgb1="0.4 0.6 0.8" rgb2="0 0 0" mark="random" markrgb="0 0 0"/>
  </asset>
</mujoco>
