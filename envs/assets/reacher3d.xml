<!--
  3-DoF reacher of Park et al. (Electronics 2025, 14, 578), our own MJCF.

  Geometry (metres): a fixed vertical base of 0.05 m; the shoulder sits on top of it at
  z = 0.05. Joint "yaw" turns about z, "shoulder" and "elbow" pitch about the local y axis
  (positive pitch points the link downwards). Link 1 is 0.1 m, link 2 is 0.1 m, and the
  fingertip sits 0.11 m along link 2 as in gymnasium's Reacher-v4, so the reach from the
  shoulder is 0.21 m and the fingertip stands 0.26 m above the floor with the arm upright.

  Actuation. Each link is a capsule of radius 0.01 m at density 1000 kg/m^3 (about 36 g);
  the fingertip sphere adds 4 g. The largest gravity torque, at the shoulder with the arm
  stretched out horizontally, is about 0.08 N m. A gear of 0.4 on ctrl in [-1, 1] gives
  0.4 N m, five times that load, so the arm holds itself anywhere with margin and can still
  accelerate. Joint damping of 0.1 N m s/rad caps the free speed near 4 rad/s and, with
  0.002 kg m^2 of armature, gives a time constant of about 30 ms (three control periods):
  slow enough to be stable at dt = 0.01 s, fast enough to cross the workspace in about a
  second. The damping is integrated implicitly (MuJoCo's eulerdamp), so it costs nothing
  in stability.

  Collisions. Every geom has contype = conaffinity = 0; the contacts that matter are listed
  as explicit pairs: both links and the fingertip against the floor, and link 2 and the
  fingertip against the base (the only non-adjacent link pairs). condim 1 (frictionless)
  keeps the constraint rows few, which is what makes MJX fast here; the collision flags of
  the task are computed from the same capsule geometry (envs/task.py).

  Solver: Newton, one iteration with 4 line-search iterations, no warm start. On this small
  problem one Newton step from the unconstrained acceleration lands close to the converged
  solution; warm-starting from the last step's acceleration made two iterations less
  accurate, not more (measured, benchmarks/RESULTS.md section 1). One iteration also
  removes the solver's while loop from MJX's step. Against MuJoCo's defaults
  (100 iterations, 50 line-search iterations, warm start) under random torques the fingertip
  stays within 0.16 mm on average (tests/envs/test_solver_options.py; benchmarks/RESULTS.md).
-->
<mujoco model="reacher3d">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 -9.81" integrator="Euler" solver="Newton"
          iterations="1" ls_iterations="4">
    <flag warmstart="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" condim="1" density="1000" rgba="0.75 0.6 0.25 1"/>
    <joint type="hinge" damping="0.1" armature="0.002"/>
    <motor gear="0.4" ctrlrange="-1 1"/>
    <pair condim="1"/>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.15 0.2"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.2" dir="0 0 -1" directional="true"/>
    <camera name="overview" pos="0.55 -0.55 0.45" xyaxes="1 1 0 -0.35 0.35 0.85"/>
    <geom name="floor" type="plane" size="1 1 0.01" material="grid"/>
    <geom name="base" type="capsule" fromto="0 0 0 0 0 0.05" size="0.02" rgba="0.3 0.3 0.3 1"/>
    <site name="shoulder" pos="0 0 0.05" size="0.005"/>

    <body name="link1" pos="0 0 0.05">
      <joint name="yaw" axis="0 0 1"/>
      <joint name="shoulder" axis="0 1 0" range="-1.9 1.9"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"/>
      <body name="link2" pos="0.1 0 0">
        <joint name="elbow" axis="0 1 0" range="-2.8 2.8"/>
        <site name="elbow" pos="0 0 0" size="0.005"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"/>
        <body name="fingertip" pos="0.11 0 0">
          <geom name="fingertip" type="sphere" size="0.01" rgba="0.9 0.2 0.2 1"/>
          <site name="fingertip" pos="0 0 0" size="0.012" type="sphere"/>
        </body>
      </body>
    </body>

    <body name="target" mocap="true" pos="0.15 0 0.1">
      <geom name="target" type="sphere" size="0.005" rgba="0.2 0.9 0.2 0.8"/>
    </body>
  </worldbody>

  <contact>
    <pair geom1="floor" geom2="link1"/>
    <pair geom1="floor" geom2="link2"/>
    <pair geom1="floor" geom2="fingertip"/>
    <pair geom1="base" geom2="link2"/>
    <pair geom1="base" geom2="fingertip"/>
  </contact>

  <actuator>
    <motor name="yaw" joint="yaw"/>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="elbow" joint="elbow"/>
  </actuator>

  <sensor>
    <touch name="fingertip_touch" site="fingertip"/>
  </sensor>
</mujoco>
