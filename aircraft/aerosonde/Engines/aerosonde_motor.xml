<?xml version="1.0"?>
<!--
  Electric motor of the Aerosonde model (uavcosim, aircraft/aerosonde).

  JSBSim's <electric_engine> delivers shaft power = throttle * <power>; the propeller
  (aerosonde_prop.xml) finds its own rpm from the torque balance.

  <power>: 867.7 W = the shaft power of the motor/propeller model of McLain's propulsion
  addendum to Beard & McLain (2012) at full throttle and V = 30 m/s, rho = 1.2682 kg/m^3:
  V_max = 44.4 V (12 cells x 3.7 V), K_V = K_Q = (1/145 rpm/V) -> 0.0659 V s/rad,
  R = 0.042 ohm, i0 = 1.5 A, D = 0.508 m, C_Q(J) = 0.005230 + 0.004970 J - 0.01664 J^2,
  solved for the motor/propeller torque balance (derivation in docs/aircraft.md):
  Omega = 660.5 rad/s (6307 rpm), J = 0.562, Q = 1.314 N m, P = Q Omega = 867.7 W,
  thrust 23.9 N against a drag of 15.0 N at 30 m/s level (a thrust margin of 1.6).
-->
<electric_engine name="aerosonde_motor">
  <power unit="WATTS"> 867.7 </power>  <!-- McLain addendum motor at full throttle, V = 30 m/s (see above) -->
</electric_engine>
