<!--
  accelcal passenger car (issues 4, 17): ~1500 kg, wheelbase 2.70 m, track 1.60 m, rolling radius 0.31 m.

  Frames: world x east, y north, z up. Chassis body frame x forward, y left, z up; its origin is the
  sprung body's centre of mass, 0.55 m above the road at static equilibrium (the reference point of a
  ReferencePath is the ground projection of this origin). The whole car's centre of mass (unsprung
  corners included) is 2.7 cm lower (VehicleParams.com_height). The `imu` site is the nominal sensor
  frame; sim/vehicle.py moves it to the configured lever arm from the chassis origin.

  Mass budget: sprung chassis 1340 kg + 4 x (carrier + knuckle 20 kg + wheel 20 kg) = 1500 kg.
  Suspension: one vertical slide joint per corner, k = 27 kN/m, c = 1.8 kN s/m. Body bounce
  f = sqrt(k / (m_s / 4)) / (2 pi) = sqrt(27000 / 335) / (2 pi) = 1.43 Hz, damping ratio
  c / (2 sqrt(k m_s / 4)) = 0.30 (Gillespie, Fundamentals of Vehicle Dynamics, ch. 5: ride 1-1.5 Hz).
  springref = -m_s g / (4 k) = -0.12172 m makes the joint position 0 at static equilibrium.
  Anti-roll bars: fixed tendons on (z_left - z_right) of each axle, 9 and 4 kN/m, i.e. 23 and 10 kN m/rad
  beside the springs' 2 x k t^2 / 2 = 69 kN m/rad: roll 5.4 deg/g, pitch 2.6 deg/g (issue 17's
  passenger-car bands 3-7 and 1-3), the front-biased bars adding understeer.

  Tyres: each wheel sphere touches only its own road patch (mocap body road_{w} with the plane
  patch_{w}, explicit pair contact_{w}); the truth stage moves each patch every physics step to the
  road surface under its wheel (grade, banking, ISO 8608 roughness: sim/road.py, sim/truth.py). The
  contact IS the tyre: its penetration is the radial deflection, solref in the direct (-stiffness,
  -damping) form with a low fixed impedance (solimp d = 0.01) so that it acts as a spring-damper
  rather than a near-rigid constraint: 200 kN/m and 150 N s/m per tyre (radial stiffness of a
  passenger-car tyre: 150-250 kN/m, Wong, Theory of Ground Vehicles, ch. 1), measured back by
  sim/vehicle.py, so the 18.4 mm static sag and the 0.31877 m sphere give a 0.310 m rolling radius
  with the chassis origin at 0.55 m (carriers at z = -0.24963). impratio = 300 keeps the friction rows
  stiff enough for the slip schedule (sim/tyre.py), which sets each pair's solreffriction damping
  at every control update so that the tyre forces follow a linear brush model with load-sensitive
  slip stiffness inside the friction cone (mu = 1, elliptic).

  Steering: front knuckles on vertical hinges, each driven by a position servo; the controller
  computes the Ackermann pair (sim/control.py). Drive: front-wheel drive; brakes on all four wheels,
  applied as wheel torques (sim/control.py). The encoder wheel (rear left, `rl_spin`) is undriven;
  its hub velocity (rl_hub_vel) and spin rate (rl_rate) give the drive's `slip` column, the
  touch sensors {w}_load the tyre loads the slip schedule reads.

  Contact filtering: no geom collides by contype/conaffinity; the four pairs are the only contacts.
-->
<mujoco model="car">
  <compiler angle="radian" autolimits="true"/>
  <option impratio="300" timestep="0.001" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>
  <size memory="2M"/>

  <default>
    <geom contype="0" conaffinity="0" density="0" rgba="0.6 0.6 0.7 1"/>
    <default class="tyre_contact">
      <pair condim="3" friction="1 1 0.005 0.0001 0.0001" solref="-1802.2 -1.3517" solimp="0.01 0.01 0.001"
            solreffriction="-0 -0.12"/>
    </default>
    <default class="wheel">
      <geom type="sphere" size="0.31877" contype="0" conaffinity="0" condim="3" friction="1.0 0.005 0.0001"
            rgba="0.1 0.1 0.1 1"/>
      <joint type="hinge" axis="0 1 0" damping="0.5" armature="0.05"/>
    </default>
    <default class="susp">
      <joint type="slide" axis="0 0 1" stiffness="27000" damping="1800" springref="-0.12172"
             range="-0.15 0.15" armature="0.1"/>
    </default>
    <default class="steer">
      <joint type="hinge" axis="0 0 1" range="-0.6 0.6" damping="300" armature="2"/>
    </default>
  </default>

  <worldbody>
    <geom name="road" type="plane" size="0 0 1" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
    <!-- road patches: one plane per tyre, moved every physics step to the road surface under its wheel -->
    <body name="road_fl" mocap="true"><geom name="patch_fl" type="plane" size="0 0 1" rgba="0 0 0 0"/></body>
    <body name="road_fr" mocap="true"><geom name="patch_fr" type="plane" size="0 0 1" rgba="0 0 0 0"/></body>
    <body name="road_rl" mocap="true"><geom name="patch_rl" type="plane" size="0 0 1" rgba="0 0 0 0"/></body>
    <body name="road_rr" mocap="true"><geom name="patch_rr" type="plane" size="0 0 1" rgba="0 0 0 0"/></body>
    <body name="chassis" pos="0 0 0.55">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1340" diaginertia="480 2100 2300"/>
      <geom name="body" type="box" size="2.2 0.85 0.35" pos="0 0 0.05"/>
      <site name="imu" pos="0 0 0" size="0.02"/>

      <body name="fl_carrier" pos="1.35 0.8 -0.24963">
        <joint name="fl_susp" class="susp"/>
        <inertial pos="0 0 0" mass="19.5" diaginertia="0.3 0.3 0.3"/>
        <body name="fl_knuckle">
          <joint name="fl_steer" class="steer"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
          <body name="fl_wheel">
            <joint name="fl_spin" class="wheel"/>
            <inertial pos="0 0 0" mass="20" diaginertia="0.55 0.9 0.55"/>
            <geom name="fl_tyre" class="wheel"/>
            <site name="fl_patch_zone" size="0.36" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>
      <body name="fr_carrier" pos="1.35 -0.8 -0.24963">
        <joint name="fr_susp" class="susp"/>
        <inertial pos="0 0 0" mass="19.5" diaginertia="0.3 0.3 0.3"/>
        <body name="fr_knuckle">
          <joint name="fr_steer" class="steer"/>
          <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
          <body name="fr_wheel">
            <joint name="fr_spin" class="wheel"/>
            <inertial pos="0 0 0" mass="20" diaginertia="0.55 0.9 0.55"/>
            <geom name="fr_tyre" class="wheel"/>
            <site name="fr_patch_zone" size="0.36" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>
      <body name="rl_carrier" pos="-1.35 0.8 -0.24963">
        <joint name="rl_susp" class="susp"/>
        <inertial pos="0 0 0" mass="20" diaginertia="0.3 0.3 0.3"/>
        <site name="rl_hub" pos="0 0 0" size="0.01"/>
        <body name="rl_wheel">
          <joint name="rl_spin" class="wheel"/>
          <inertial pos="0 0 0" mass="20" diaginertia="0.55 0.9 0.55"/>
          <geom name="rl_tyre" class="wheel"/>
          <site name="rl_patch_zone" size="0.36" rgba="0 0 0 0"/>
        </body>
      </body>
      <body name="rr_carrier" pos="-1.35 -0.8 -0.24963">
        <joint name="rr_susp" class="susp"/>
        <inertial pos="0 0 0" mass="20" diaginertia="0.3 0.3 0.3"/>
        <site name="rr_hub" pos="0 0 0" size="0.01"/>
        <body name="rr_wheel">
          <joint name="rr_spin" class="wheel"/>
          <inertial pos="0 0 0" mass="20" diaginertia="0.55 0.9 0.55"/>
          <geom name="rr_tyre" class="wheel"/>
          <site name="rr_patch_zone" size="0.36" rgba="0 0 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair name="contact_fl" class="tyre_contact" geom1="patch_fl" geom2="fl_tyre"/>
    <pair name="contact_fr" class="tyre_contact" geom1="patch_fr" geom2="fr_tyre"/>
    <pair name="contact_rl" class="tyre_contact" geom1="patch_rl" geom2="rl_tyre"/>
    <pair name="contact_rr" class="tyre_contact" geom1="patch_rr" geom2="rr_tyre"/>
  </contact>

  <tendon>
    <!-- anti-roll bars: a torsion bar between the left and right suspension joints of an axle -->
    <fixed name="arb_front" stiffness="9000"><joint joint="fl_susp" coef="1"/><joint joint="fr_susp" coef="-1"/></fixed>
    <fixed name="arb_rear" stiffness="4000"><joint joint="rl_susp" coef="1"/><joint joint="rr_susp" coef="-1"/></fixed>
  </tendon>

  <actuator>
    <position name="steer_fl" joint="fl_steer" kp="20000" ctrlrange="-0.6 0.6"/>
    <position name="steer_fr" joint="fr_steer" kp="20000" ctrlrange="-0.6 0.6"/>
    <motor name="torque_fl" joint="fl_spin" ctrlrange="-4000 4000"/>
    <motor name="torque_fr" joint="fr_spin" ctrlrange="-4000 4000"/>
    <motor name="torque_rl" joint="rl_spin" ctrlrange="-4000 4000"/>
    <motor name="torque_rr" joint="rr_spin" ctrlrange="-4000 4000"/>
  </actuator>

  <custom>
    <!-- the tyre's effective rolling radius r_eff = R - kappa * deflection, which the encoder wheel's spin follows
         (a radial tyre: 0.1, MF-Tyre 6.1 at its nominal load; sim/vehicle/car.py DEFAULT_ROLLING_KAPPA) -->
    <numeric name="tyre_rolling_kappa" data="0.1"/>
  </custom>

  <sensor>
    <accelerometer name="imu_acc" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <framepos name="imu_pos" objtype="site" objname="imu"/>
    <framelinvel name="imu_vel" objtype="site" objname="imu"/>
    <framepos name="rl_hub_pos" objtype="site" objname="rl_hub"/>
    <framepos name="chassis_pos" objtype="body" objname="chassis"/>
    <framequat name="chassis_quat" objtype="body" objname="chassis"/>
    <framelinvel name="chassis_vel" objtype="body" objname="chassis"/>
    <jointpos name="rl_angle" joint="rl_spin"/>
    <jointvel name="rl_rate" joint="rl_spin"/>
    <velocimeter name="rl_hub_vel" site="rl_hub"/>
    <touch name="fl_load" site="fl_patch_zone"/>
    <touch name="fr_load" site="fr_patch_zone"/>
    <touch name="rl_load" site="rl_patch_zone"/>
    <touch name="rr_load" site="rr_patch_zone"/>
    <jointpos name="fl_steer_angle" joint="fl_steer"/>
    <jointpos name="fr_steer_angle" joint="fr_steer"/>
  </sensor>
</mujoco>
