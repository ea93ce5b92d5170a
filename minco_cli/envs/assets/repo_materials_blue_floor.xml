<!-- Materials of the authors' Distracted DMC for domains whose floor is replaced by the video
     (cartpole, and every domain other than cheetah, walker and hopper): the floor checker is
     blue-dominant so the mask (B > G) & (B > R) selects it, and "decoration" (cartpole's rails)
     is recoloured from dm-control's blue to the body colour so the mask leaves it alone. The other
     materials keep dm-control's colours. -->
<mujoco>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="300" height="300"
             rgb1="0.1 0.1 0.4" rgb2="0.2 0.2 0.8" mark="edge" markrgb="0.1 0.1 0.4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.2"/>
    <material name="self" rgba="0.7 0.5 0.3 1"/>
    <material name="self_default" rgba="0.7 0.5 0.3 1"/>
    <material name="self_highlight" rgba="0 0.5 0.3 1"/>
    <material name="effector" rgba="0.7 0.4 0.2 1"/>
    <material name="effector_default" rgba="0.7 0.4 0.2 1"/>
    <material name="effector_highlight" rgba="0 0.5 0.3 1"/>
    <material name="decoration" rgba="0.7 0.5 0.3 1"/>
    <material name="eye" rgba="0 0.2 1 1"/>
    <material name="target" rgba="0.6 0.3 0.3 1"/>
    <material name="target_default" rgba="0.6 0.3 0.3 1"/>
    <material name="target_highlight" rgba="0.6 0.3 0.3 0.4"/>
    <material name="site" rgba="0.5 0.5 0.5 0.3"/>
  </asset>
</mujoco>
