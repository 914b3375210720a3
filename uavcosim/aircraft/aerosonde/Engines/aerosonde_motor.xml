<?xml version="1.0"?>
<!--
  Propulsion of the Aerosonde model (uavcosim, aircraft/aerosonde): a thrust-commanded electric
  drive, thrust = throttle * T_max, no propeller torque (the book's model has none: k_T_P = 0 [BM]).

  Why not a JSBSim propeller: with a 20 in propeller (rotor inertia ~2e-3 kg m^2) JSBSim's
  propeller model is stiff at zero rpm (its first step applies P/(1 rad/s) of torque) and
  JSBSim's trim could not trim the model (docs/aircraft.md records what was tried).

  How the number below becomes thrust: JSBSim's <electric_engine> hands throttle * <power>,
  converted to ft lbf/s, to its thruster; the "direct" thruster (aerosonde_thrust.xml) uses that
  number as thrust in lbf. So <power> = T_max[lbf] / 0.7375621 (ft lbf/s per W).

  T_max = 23.86 N (5.364 lbf): the thrust at full throttle and V = 30 m/s of the motor/propeller
  model of McLain's propulsion addendum to Beard and McLain (2012): V_max = 44.4 V, K_V = 145 rpm/V
  (K_Q = K_V = 0.0659 V s/rad), R = 0.042 ohm, i0 = 1.5 A, D = 0.508 m,
  C_T = 0.09357 - 0.06044 J - 0.1079 J^2, C_Q = 0.005230 + 0.004970 J - 0.01664 J^2, rho = 1.2682,
  torque balance solved for Omega = 660.5 rad/s (6307 rpm), J = 0.562 (docs/aircraft.md).
  Against a drag of 15.0 N at 30 m/s level this is a thrust margin of 1.59 (trim throttle ~0.63).
-->
<electric_engine name="aerosonde_motor">
  <power unit="WATTS"> 7.2727 </power>  <!-- = 5.364 lbf / 0.7375621: T_max = 23.86 N (see above) -->
</electric_engine>
