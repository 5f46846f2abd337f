<mujoco model="crazyflie">
  <!-- Written by jaxogn.sim.mjx_backend.crazyflie_mjcf from VehicleParams. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" jacobian="sparse" gravity="0 0 -9.81" density="0" viscosity="0">
    <flag contact="disable" constraint="disable" spring="disable" damper="disable" eulerdamp="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" group="1" rgba="0.15 0.15 0.15 1"/>
  </default>
  <worldbody>
    <body name="crazyflie" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="1.6572e-05 1.6656e-05 2.9262e-05"/>
      <geom name="frame" type="box" size="0.015 0.015 0.003" rgba="0.2 0.5 0.2 1"/>
      <geom name="arm1" type="capsule" fromto="0 0 0 0.032526914 -0.032526914 0" size="0.0025"/>
      <geom name="motor1" type="cylinder" pos="0.032526914 -0.032526914 0" size="0.0035 0.005"/>
      <geom name="prop1" type="cylinder" pos="0.032526914 -0.032526914 0.008" size="0.0225 0.0005" rgba="0.8 0.1 0.1 0.6"/>
      <geom name="arm2" type="capsule" fromto="0 0 0 -0.032526914 -0.032526914 0" size="0.0025"/>
      <geom name="motor2" type="cylinder" pos="-0.032526914 -0.032526914 0" size="0.0035 0.005"/>
      <geom name="prop2" type="cylinder" pos="-0.032526914 -0.032526914 0.008" size="0.0225 0.0005" rgba="0.1 0.1 0.1 0.6"/>
      <geom name="arm3" type="capsule" fromto="0 0 0 -0.032526914 0.032526914 0" size="0.0025"/>
      <geom name="motor3" type="cylinder" pos="-0.032526914 0.032526914 0" size="0.0035 0.005"/>
      <geom name="prop3" type="cylinder" pos="-0.032526914 0.032526914 0.008" size="0.0225 0.0005" rgba="0.1 0.1 0.1 0.6"/>
      <geom name="arm4" type="capsule" fromto="0 0 0 0.032526914 0.032526914 0" size="0.0025"/>
      <geom name="motor4" type="cylinder" pos="0.032526914 0.032526914 0" size="0.0035 0.005"/>
      <geom name="prop4" type="cylinder" pos="0.032526914 0.032526914 0.008" size="0.0225 0.0005" rgba="0.8 0.1 0.1 0.6"/>
      <site name="m1" pos="0.032526914 -0.032526914 0" size="0.002"/>
      <site name="m2" pos="-0.032526914 -0.032526914 0" size="0.002"/>
      <site name="m3" pos="-0.032526914 0.032526914 0" size="0.002"/>
      <site name="m4" pos="0.032526914 0.032526914 0" size="0.002"/>
    </body>
  </worldbody>
  <actuator>
    <general name="motor1" site="m1" gear="0 0 1 0 0 0.005964552" ctrllimited="false"/>
    <general name="motor2" site="m2" gear="0 0 1 0 0 -0.005964552" ctrllimited="false"/>
    <general name="motor3" site="m3" gear="0 0 1 0 0 0.005964552" ctrllimited="false"/>
    <general name="motor4" site="m4" gear="0 0 1 0 0 -0.005964552" ctrllimited="false"/>
  </actuator>
</mujoco>
