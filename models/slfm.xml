<!--
  Single-link flexible manipulator (SLFM), lumped two-hinge model.
  Liu, Lai, Dian, Sensors 2026, Section 2.1 and Table 1; derivation in models/README.md.

  Generalized coordinates: q = (theta, alpha), both rotations about the same vertical
  axis (z). The arm moves in the horizontal plane, so gravity does no work (Assumption 4).
    T = 1/2 J_eq thetadot^2 + 1/2 J_l (thetadot + alphadot)^2,   V = 1/2 K_s alpha^2
  The values below are the Table 1 defaults; slfm_mujoco.model.build_model() overrides
  them from PlantParams, and tests/test_model.py keeps this file and the defaults equal.
-->
<mujoco model="slfm">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- RK4: the plant is linear and smooth, so a 4th-order explicit method with the default
       1e-4 s step matches the exact solution to ~1e-12 rad (see models/README.md). -->
  <!-- No contacts and no constraints: the geoms are visual only (contype 0), and the model
       has no joint limits, equalities or frictionloss (the hub's friction is applied as a
       joint force, slfm_mujoco/plant/friction.py). Switching off MuJoCo's collision and
       constraint stages leaves every result bit for bit the same and makes a step about
       a quarter cheaper (models/README.md, "Solver flags"). -->
  <option timestep="0.0001" integrator="RK4">
    <flag contact="disable" constraint="disable"/>
  </option>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
    </default>
  </default>

  <asset>
    <material name="hub" rgba="0.25 0.25 0.3 1"/>
    <material name="link" rgba="0.85 0.55 0.15 1"/>
    <material name="tip" rgba="0.8 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 0">
      <geom name="base_plate" class="visual" type="cylinder" size="0.08 0.02" pos="0 0 -0.04"
            material="hub"/>

      <!-- Motor hub: angle theta. -->
      <body name="hub" pos="0 0 0">
        <!-- J_eq = 0.0156 kg m^2 about z (Table 1); disk-shaped inertia (J/2, J/2, J),
             mass 1 kg on the axis: neither the mass nor the x/y inertia enters the planar
             dynamics. -->
        <inertial pos="0 0 0" mass="1" diaginertia="0.0078 0.0078 0.0156"/>
        <!-- B_eq = 0.6153 N m s/rad (Table 1, printed as "Nm"). -->
        <joint name="hub" type="hinge" axis="0 0 1" damping="0.6153"/>
        <geom name="hub_drum" class="visual" type="cylinder" size="0.05 0.02" material="hub"/>

        <!-- Flexible link: elastic deflection alpha of the tip, about the same axis. -->
        <body name="link" pos="0 0 0">
          <!-- J_l = 0.0312 kg m^2 about the hub axis (Table 1), modelled as a uniform rod of
               length L = 0.5 m (drawing length, not in Table 1): mass m = 3 J_l / L^2 =
               0.3744 kg, centre of mass at L/2, inertia about the centre m L^2/12 = J_l/4. -->
          <inertial pos="0.25 0 0" mass="0.3744" diaginertia="0.000078 0.0078 0.0078"/>
          <!-- K_s = 7.7886 N m/rad (Table 1); link damping B_l = 0 (Section 2.1). -->
          <joint name="link" type="hinge" axis="0 0 1" stiffness="7.7886" damping="0"/>
          <geom name="link_bar" class="visual" type="box" size="0.25 0.008 0.012"
                pos="0.25 0 0" material="link"/>
          <geom name="tip_mass" class="visual" type="sphere" size="0.02" pos="0.5 0 0"
                material="tip"/>
          <site name="tip" pos="0.5 0 0" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Motor torque tau = u on the hub [N m], gear 1 (eq. 1); no force limit: the
         controllers' torque limits are theirs to enforce. -->
    <motor name="motor" joint="hub" gear="1"/>
  </actuator>
</mujoco>
