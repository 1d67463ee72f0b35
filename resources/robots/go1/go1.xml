<!--
  Unitree Go1, written for legged_fault from the published facts (masses, centres of
  mass, principal inertias and their orientations, kinematics, joint and torque limits
  of the Unitree description as collected in MuJoCo Menagerie, BSD-3).

  Joint order everywhere in legged_fault: FL, FR, RL, RR legs x hip, thigh, calf.
  Actuators are MuJoCo position servos carrying the paper's PD law at every 5 ms
  physics step, tau = clip(Kp (q_des - q) - Kd qdot, +-limit) with Kp 28.5, Kd 0.72;
  the torque limits are their forceranges. The simulator rescales gains and
  forceranges per env (legged_fault/envs/mujoco_cpu.py) so that motor strength and a
  weakened motor scale the torque after the clip, as the paper defines k_tau.
  Velocity limits (30.1 rad/s hip/thigh, 20.06 rad/s calf) are kept in the config:
  MuJoCo joints have none.

  Collision: foot spheres, knee spheres and a trunk box only, and never with each other
  (contype 1 / conaffinity 0 on the robot, the terrain has conaffinity 1). The feet
  carry priority 1, so their friction, not the ground's, sets each foot contact
  (MuJoCo would otherwise take the larger of the two).
-->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" integrator="Euler" cone="pyramidal" impratio="1"/>

  <default>
    <geom contype="0" conaffinity="0" condim="3"/>
    <joint armature="0.01" damping="0" frictionloss="0"/>
    <default class="hip">
      <joint axis="1 0 0" range="-0.863 0.863"/>
      <position kp="28.5" kv="0.72" forcerange="-23.7 23.7"/>
    </default>
    <default class="thigh">
      <joint axis="0 1 0" range="-0.686 4.501"/>
      <position kp="28.5" kv="0.72" forcerange="-23.7 23.7"/>
    </default>
    <default class="calf">
      <joint axis="0 1 0" range="-2.818 -0.888"/>
      <position kp="28.5" kv="0.72" forcerange="-35.55 35.55"/>
    </default>
    <default class="visual">
      <geom group="1" density="0" rgba="0.25 0.25 0.28 1"/>
    </default>
    <default class="collision">
      <geom group="3" contype="1" conaffinity="0" density="0"/>
    </default>
    <default class="foot">
      <geom group="3" contype="1" conaffinity="0" density="0" type="sphere" size="0.023" friction="0.8 0.02 0.01" priority="1" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="knee">
      <geom group="3" contype="1" conaffinity="0" density="0" type="sphere" size="0.028"/>
    </default>
    <default class="contact_zone">
      <site group="4" rgba="1 0.3 0.3 0.3"/>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.34">
      <freejoint name="root"/>
      <inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996" mass="5.204"
                diaginertia="0.0716565 0.0630105 0.0168101"/>
      <geom name="trunk_visual" class="visual" type="box" size="0.1881 0.04675 0.057" rgba="0.8 0.8 0.82 1"/>
      <geom name="trunk" class="collision" type="box" size="0.1881 0.04675 0.057"/>
      <site name="imu" pos="0 0 0"/>
      <site name="trunk" class="contact_zone" type="box" size="0.196 0.055 0.065"/>
      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341" mass="0.68"
                  diaginertia="7.34064e-04 4.68438e-04 3.98719e-04"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 0.045 0" quat="0.707107 0.707107 0 0"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="4.78717e-03 4.60903e-03 7.09268e-04"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.0245" fromto="0 0 0 0 0 -0.213"/>
          <geom name="FL_knee" class="knee" pos="0 0 -0.213"/>
          <site name="FL_knee" class="contact_zone" type="sphere" size="0.032" pos="0 0 -0.213"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862"
                      diaginertia="1.49767e-03 1.48468e-03 3.58427e-05"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.012" fromto="0 0 0 0 0 -0.213"/>
            <geom name="FL_foot" class="foot" pos="0 0 -0.213"/>
            <site name="FL_foot" class="contact_zone" type="sphere" size="0.027" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>
      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891" mass="0.68"
                  diaginertia="7.34064e-04 4.68438e-04 3.98719e-04"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 -0.045 0" quat="0.707107 0.707107 0 0"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="4.78717e-03 4.60903e-03 7.09268e-04"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.0245" fromto="0 0 0 0 0 -0.213"/>
          <geom name="FR_knee" class="knee" pos="0 0 -0.213"/>
          <site name="FR_knee" class="contact_zone" type="sphere" size="0.032" pos="0 0 -0.213"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862"
                      diaginertia="1.49767e-03 1.48468e-03 3.58427e-05"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.012" fromto="0 0 0 0 0 -0.213"/>
            <geom name="FR_foot" class="foot" pos="0 0 -0.213"/>
            <site name="FR_foot" class="contact_zone" type="sphere" size="0.027" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027" mass="0.68"
                  diaginertia="7.34064e-04 4.68438e-04 3.98719e-04"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 0.045 0" quat="0.707107 0.707107 0 0"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="4.78717e-03 4.60903e-03 7.09268e-04"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.0245" fromto="0 0 0 0 0 -0.213"/>
          <geom name="RL_knee" class="knee" pos="0 0 -0.213"/>
          <site name="RL_knee" class="contact_zone" type="sphere" size="0.032" pos="0 0 -0.213"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862"
                      diaginertia="1.49767e-03 1.48468e-03 3.58427e-05"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.012" fromto="0 0 0 0 0 -0.213"/>
            <geom name="RL_foot" class="foot" pos="0 0 -0.213"/>
            <site name="RL_foot" class="contact_zone" type="sphere" size="0.027" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169" mass="0.68"
                  diaginertia="7.34064e-04 4.68438e-04 3.98719e-04"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 -0.045 0" quat="0.707107 0.707107 0 0"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="4.78717e-03 4.60903e-03 7.09268e-04"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.0245" fromto="0 0 0 0 0 -0.213"/>
          <geom name="RR_knee" class="knee" pos="0 0 -0.213"/>
          <site name="RR_knee" class="contact_zone" type="sphere" size="0.032" pos="0 0 -0.213"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592" mass="0.195862"
                      diaginertia="1.49767e-03 1.48468e-03 3.58427e-05"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.012" fromto="0 0 0 0 0 -0.213"/>
            <geom name="RR_foot" class="foot" pos="0 0 -0.213"/>
            <site name="RR_foot" class="contact_zone" type="sphere" size="0.027" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FL_hip" joint="FL_hip_joint" class="hip"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="thigh"/>
    <position name="FL_calf" joint="FL_calf_joint" class="calf"/>
    <position name="FR_hip" joint="FR_hip_joint" class="hip"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="thigh"/>
    <position name="FR_calf" joint="FR_calf_joint" class="calf"/>
    <position name="RL_hip" joint="RL_hip_joint" class="hip"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="thigh"/>
    <position name="RL_calf" joint="RL_calf_joint" class="calf"/>
    <position name="RR_hip" joint="RR_hip_joint" class="hip"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="thigh"/>
    <position name="RR_calf" joint="RR_calf_joint" class="calf"/>
  </actuator>

  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
    <touch name="FL_foot_touch" site="FL_foot"/>
    <touch name="FR_foot_touch" site="FR_foot"/>
    <touch name="RL_foot_touch" site="RL_foot"/>
    <touch name="RR_foot_touch" site="RR_foot"/>
    <touch name="trunk_touch" site="trunk"/>
    <touch name="FL_knee_touch" site="FL_knee"/>
    <touch name="FR_knee_touch" site="FR_knee"/>
    <touch name="RL_knee_touch" site="RL_knee"/>
    <touch name="RR_knee_touch" site="RR_knee"/>
    <framepos name="FL_foot_pos" objtype="site" objname="FL_foot"/>
    <framepos name="FR_foot_pos" objtype="site" objname="FR_foot"/>
    <framepos name="RL_foot_pos" objtype="site" objname="RL_foot"/>
    <framepos name="RR_foot_pos" objtype="site" objname="RR_foot"/>
    <framelinvel name="FL_foot_vel" objtype="site" objname="FL_foot"/>
    <framelinvel name="FR_foot_vel" objtype="site" objname="FR_foot"/>
    <framelinvel name="RL_foot_vel" objtype="site" objname="RL_foot"/>
    <framelinvel name="RR_foot_vel" objtype="site" objname="RR_foot"/>
  </sensor>
</mujoco>
