<!--
  Quarter-car active-suspension test rig of Yoshimura, Kume, Kurimoto and Hino (2001), Fig. 1.

  Coordinates: every slide joint's position is the displacement of its mass from the static
  equilibrium under gravity (z1 car body, z2 wheel, w' = w_prime the vibrator table m3), in metres,
  positive up. The springs carry the weight through their preloads (springlength / springref),
  so qpos = 0 is at rest and the bump-spring gap of eq. 1 is centred on it.
  qcsim.model recomputes the preloads from the masses and gravity whenever a parameter is
  overridden; the values below are those of the paper's section 6 and g = 9.81 m/s^2.
  Parameter table and modelling choices: models/README.md.
-->
<mujoco model="quarter_car">
  <compiler angle="radian" autolimits="true"/>

  <!-- RK4 at 0.5 ms: see models/README.md (timestep study). Control period 10 ms = 20 steps. -->
  <option timestep="0.0005" integrator="RK4" gravity="0 0 -9.81">
    <!-- No contacts and no constraints on this rig: skipping those stages changes no bit and
         saves a fifth of each step (models/README.md). Pole friction re-enables constraints. -->
    <flag contact="disable" constraint="disable"/>
  </option>

  <custom>
    <!-- Sampling and control period Δt (section 6); the control layer reads it from here. -->
    <numeric name="control_period_s" data="0.01"/>
    <!-- Pneumatic delay d = l·Δt (eq. 23), applied by the control layer's delay line; see
         models/README.md for why not by the actuator's own delay attribute. -->
    <numeric name="pneumatic_delay_s" data="0.04"/>
    <!-- Valve dynamics: first-order lag of the applied force after the delay, time constant in
         seconds; 0 (the paper's model) is none. Applied by the control layer (models/README.md). -->
    <numeric name="valve_time_constant_s" data="0"/>
  </custom>

  <default>
    <default class="rig_mass">
      <joint type="slide" axis="0 0 1" damping="0" armature="0"/>
      <geom type="box" contype="0" conaffinity="0" mass="0" group="1"/>
    </default>
    <default class="guide_pole">
      <geom type="cylinder" size="0.012" contype="0" conaffinity="0" mass="0" rgba="0.6 0.6 0.65 1" group="1"/>
    </default>
    <default class="spring">
      <tendon rgba="0.9 0.6 0.1 1" width="0.004"/>
    </default>
  </default>

  <worldbody>
    <!-- The two guide poles of Fig. 1: visual only, the slide joints do the guiding. -->
    <geom name="guide_pole_left" class="guide_pole" fromto="-0.22 0 0 -0.22 0 1.0"/>
    <geom name="guide_pole_right" class="guide_pole" fromto="0.22 0 0 0.22 0 1.0"/>

    <body name="car_body" pos="0 0 0.75">
      <!-- frictionloss: Coulomb friction of the guide poles on the body, N (0: the paper's model,
           which folds it into c). A value > 0 turns MuJoCo's constraint stage back on. -->
      <joint name="z1" class="rig_mass" frictionloss="0"/>
      <inertial pos="0 0 0" mass="44.3" diaginertia="0.5 0.5 0.5"/>
      <geom name="car_body" class="rig_mass" size="0.2 0.15 0.06" rgba="0.2 0.4 0.8 1"/>
      <site name="accelerometer_S1" pos="0 0 0" size="0.01"/>
    </body>

    <body name="wheel" pos="0 0 0.42">
      <joint name="z2" class="rig_mass" frictionloss="0"/>
      <inertial pos="0 0 0" mass="11.41" diaginertia="0.1 0.1 0.1"/>
      <geom name="wheel" class="rig_mass" size="0.16 0.1 0.04" rgba="0.15 0.15 0.15 1"/>
    </body>

    <body name="vibrator_table" pos="0 0 0.15">
      <!-- damping: c3, the table's damping to ground. Eq. 4 has none; Assumed 3 % of critical,
           2·0.03·sqrt((k2' + K)·m3) = 47.8 N s/m (see models/README.md). -->
      <joint name="w_prime" class="rig_mass" damping="47.8"/>
      <inertial pos="0 0 0" mass="2.88" diaginertia="0.01 0.01 0.01"/>
      <geom name="vibrator_table" class="rig_mass" size="0.12 0.08 0.02" rgba="0.5 0.3 0.2 1"/>
    </body>
  </worldbody>

  <tendon>
    <!-- k1 and c: force -k1 (L - L0) - c dL/dt along L = z1 - z2; L0 = m1 g / k1 carries the body. -->
    <fixed name="suspension" class="spring" stiffness="15000" damping="100" springlength="0.02897220">
      <joint joint="z1" coef="1"/>
      <joint joint="z2" coef="-1"/>
    </fixed>
    <!-- k1' bump springs (eq. 1): dead band [-a, a], no force inside, linear outside. -->
    <fixed name="bump_springs" class="spring" stiffness="20000" springlength="-0.0014 0.0014">
      <joint joint="z1" coef="1"/>
      <joint joint="z2" coef="-1"/>
    </fixed>
    <!-- k2' tire spring on z2 - w'; L0 = (m1 + m2) g / k2'. -->
    <fixed name="tire" class="spring" stiffness="120000" springlength="0.004554293">
      <joint joint="z2" coef="1"/>
      <joint joint="w_prime" coef="-1"/>
    </fixed>
    <!-- K support spring under m3; L0 = (m1 + m2 + m3) g / K. -->
    <fixed name="support_spring" class="spring" stiffness="100000" springlength="0.005747679">
      <joint joint="w_prime" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <!-- Vibrator force f_e on m3 (eq. 4), newtons; the road is w = f_e / K. -->
    <motor name="vibrator" joint="w_prime" gear="1"/>
    <!-- Pneumatic actuator u (eq. 2-3), newtons: +u on m1, -u on m2. ctrl is the force applied
         now, after the delay (pneumatic_delay_s above). -->
    <motor name="pneumatic" tendon="suspension" gear="1"/>
  </actuator>

  <sensor>
    <accelerometer name="S1_body_accelerometer" site="accelerometer_S1"/>
    <jointvel name="S2_body_velocity" joint="z1"/>
    <jointvel name="S3_wheel_velocity" joint="z2"/>
    <jointpos name="S4_body_position" joint="z1"/>
    <jointpos name="S5_wheel_position" joint="z2"/>
    <jointpos name="S6_table_position" joint="w_prime"/>
    <actuatorfrc name="pneumatic_force" actuator="pneumatic"/>
    <actuatorfrc name="vibrator_force" actuator="vibrator"/>
  </sensor>
</mujoco>
