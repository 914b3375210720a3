<?xml version="1.0"?>
<!--
  Aerosonde-class small UAV for JSBSim (uavcosim project, aircraft/aerosonde).

  Data source (every number below names its source):
    [BM]  R. W. Beard and T. W. McLain, "Small Unmanned Aircraft: Theory and Practice",
          Princeton University Press, 2012, Appendix E (Aerosonde UAV); the same numbers are in
          uavcosim/airframe.py (AEROSONDE) and docs/sources/aerosonde-beard-mclain.md, and
          tests/test_aircraft_aerosonde.py checks that this file and airframe.py agree.
    [BM-4] the book's Chapter 4 force and moment model (lift with the sigmoid stall blending,
          quadratic drag polar, rate derivatives on p b/(2V), q c/(2V), r b/(2V)).
    [MA]  McLain's propulsion addendum to [BM] (motor and propeller fit), see Engines/.
    [EST] engineering estimate of this project where [BM] gives nothing (named as such).

  Units: JSBSim English units (ft, ft^2, slug ft^2, lbm, inch) with the SI value of [BM] in the
  comment: 1 ft = 0.3048 m, 1 slug ft^2 = 1.3558179 kg m^2, 1 lbm = 0.45359237 kg.

  Axes and signs: [BM] body axes (x forward, y right, z down). Control deflections are used in
  the book's sign, which is also JSBSim's own convention (checked on JSBSim's c172x):
    fcs/aileron-pos-rad > 0  ->  C_ell_delta_a > 0: right wing down,
    fcs/elevator-pos-rad > 0 ->  C_m_delta_e < 0: nose down,
    fcs/rudder-pos-rad > 0   ->  C_n_delta_r < 0: nose left.
  The project's Command is mapped onto fcs/*-cmd-norm in ONE place, uavcosim/plants/jsbsim.py
  (_surface_norms); see docs/aircraft.md.
-->
<fdm_config name="aerosonde" version="2.0" release="BETA"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author> uavcosim project </author>
    <filecreationdate> 2026-12-12 </filecreationdate>
    <version> 1.0 </version>
    <description> Aerosonde-class small UAV, Beard and McLain (2012) Appendix E data </description>
    <reference refID="BM" author="R. W. Beard, T. W. McLain"
               title="Small Unmanned Aircraft: Theory and Practice, Appendix E" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="FT2"> 5.920151 </wingarea>   <!-- S = 0.55 m^2 [BM] -->
    <wingspan unit="FT"> 9.5 </wingspan>        <!-- b = 2.8956 m [BM] -->
    <chord unit="FT"> 0.6231627 </chord>         <!-- c = 0.18994 m [BM] -->
    <!-- The moment data of [BM] are about the centre of gravity: reference point = CG. -->
    <location name="AERORP" unit="IN"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="EYEPOINT" unit="IN"> <x> -10.0 </x> <y> 0.0 </y> <z> 2.0 </z> </location> <!-- [EST] -->
    <location name="VRP" unit="IN"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="SLUG*FT2"> 0.6080462 </ixx>   <!-- Jx = 0.8244 kg m^2 [BM] -->
    <iyy unit="SLUG*FT2"> 0.8371330 </iyy>   <!-- Jy = 1.135 kg m^2 [BM] -->
    <izz unit="SLUG*FT2"> 1.2973718 </izz>   <!-- Jz = 1.759 kg m^2 [BM] -->
    <!-- Jxz = +0.1204 kg m^2 [BM] = 0.0888025 slug ft^2, with the book's inertia matrix
         [[Jx, 0, -Jxz], [0, Jy, 0], [-Jxz, 0, Jz]].  JSBSim puts <ixz> into the (1,3) element
         of its inertia matrix unchanged ("the sign of the inertia cross products are not
         modified by JSBSim", FGMassBalance.h; the xz product is the same in the structural and
         body frames), so the book's matrix needs ixz = -Jxz.  A test reads the matrix back from
         JSBSim (FGMassBalance.get_J) and compares it with the book's. -->
    <ixz unit="SLUG*FT2"> -0.0888025 </ixz>
    <emptywt unit="LBS"> 29.762405 </emptywt>   <!-- m = 13.5 kg [BM] -->
    <location name="CG" unit="IN"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </mass_balance>

  <!-- Ground reactions [EST]: a small tricycle skid layout 10 in below the CG so that the model is
       complete (JSBSim needs contact points); the UAV starts airborne and touching the ground is a
       divergence in uavcosim. Structural frame: x aft, y right, z up (inches). Springs: about
       1 inch static deflection under 30 lb. -->
  <ground_reactions>
    <contact type="BOGEY" name="NOSE">
      <location unit="IN"> <x> -15.0 </x> <y> 0.0 </y> <z> -10.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.05 </rolling_friction>
      <spring_coeff unit="LBS/FT"> 150.0 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 15.0 </damping_coeff>
      <max_steer unit="DEG"> 0.0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="LEFT_MAIN">
      <location unit="IN"> <x> 3.0 </x> <y> -8.0 </y> <z> -10.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.05 </rolling_friction>
      <spring_coeff unit="LBS/FT"> 300.0 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 30.0 </damping_coeff>
      <max_steer unit="DEG"> 0.0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="RIGHT_MAIN">
      <location unit="IN"> <x> 3.0 </x> <y> 8.0 </y> <z> -10.0 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.05 </rolling_friction>
      <spring_coeff unit="LBS/FT"> 300.0 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 30.0 </damping_coeff>
      <max_steer unit="DEG"> 0.0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WING_TIP">
      <location unit="IN"> <x> 0.0 </x> <y> -57.0 </y> <z> 0.0 </z> </location> <!-- b/2 [BM] -->
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="LBS/FT"> 300.0 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 30.0 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WING_TIP">
      <location unit="IN"> <x> 0.0 </x> <y> 57.0 </y> <z> 0.0 </z> </location> <!-- b/2 [BM] -->
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="LBS/FT"> 300.0 </spring_coeff>
      <damping_coeff unit="LBS/FT/SEC"> 30.0 </damping_coeff>
    </contact>
  </ground_reactions>

  <!-- Propulsion [MA]: thrust-commanded electric drive along the body x axis through the CG (the
       book's model has no thrust moment and no propeller torque), files in aircraft/aerosonde/Engines/
       (JSBSim looks in <aircraft dir>/Engines before its engine path). -->
  <propulsion>
    <engine file="aerosonde_motor">
      <thruster file="aerosonde_thrust">
        <location unit="IN"> <x> -12.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>  <!-- [EST] nose -->
        <orient unit="DEG"> <pitch> 0.0 </pitch> <roll> 0.0 </roll> <yaw> 0.0 </yaw> </orient>
      </thruster>
    </engine>
  </propulsion>

  <!-- Flight control system. Each surface: the normalised command (-1..1, JSBSim's usual
       fcs/*-cmd-norm, plus the trim input) is clipped to -1..1 and scaled by the surface's maximum
       deflection, with no servo dynamics (Eq. 5 has none; a rate-limited actuator also freezes during JSBSim's trim, whose
       time step is zero).  Maximum deflections: aileron 25 deg and rudder
       30 deg (Eq. 6 of the paper); elevator 25 deg [EST] (the paper bounds only delta_a and
       delta_r).  -->
  <flight_control name="aerosonde">
    <property value="0.436332313"> fcs/aileron-max-rad </property>   <!-- 25 deg, Eq. 6 -->
    <property value="0.523598776"> fcs/rudder-max-rad </property>    <!-- 30 deg, Eq. 6 -->
    <property value="0.436332313"> fcs/elevator-max-rad </property>  <!-- 25 deg [EST] -->

    <channel name="Pitch">
      <summer name="fcs/pitch-trim-sum">
        <input> fcs/elevator-cmd-norm </input>
        <input> fcs/pitch-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <pure_gain name="fcs/elevator-control">
        <input> fcs/pitch-trim-sum </input>
        <gain> fcs/elevator-max-rad </gain>
      </pure_gain>
      <actuator name="fcs/elevator-actuator">
        <input> fcs/elevator-control </input>
        <output> fcs/elevator-pos-rad </output>
      </actuator>
    </channel>

    <channel name="Roll">
      <summer name="fcs/roll-trim-sum">
        <input> fcs/aileron-cmd-norm </input>
        <input> fcs/roll-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <pure_gain name="fcs/aileron-control">
        <input> fcs/roll-trim-sum </input>
        <gain> fcs/aileron-max-rad </gain>
      </pure_gain>
      <actuator name="fcs/aileron-actuator">
        <input> fcs/aileron-control </input>
        <output> fcs/aileron-pos-rad </output>
      </actuator>
    </channel>

    <channel name="Yaw">
      <summer name="fcs/yaw-trim-sum">
        <input> fcs/rudder-cmd-norm </input>
        <input> fcs/yaw-trim-cmd-norm </input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <pure_gain name="fcs/rudder-control">
        <input> fcs/yaw-trim-sum </input>
        <gain> fcs/rudder-max-rad </gain>
      </pure_gain>
      <actuator name="fcs/rudder-actuator">
        <input> fcs/rudder-control </input>
        <output> fcs/rudder-pos-rad </output>
      </actuator>
    </channel>
  </flight_control>

  <aerodynamics>
    <!-- Range JSBSim's trim searches for alpha [EST]: below the book's stall blending (alpha0 = 27 deg). -->
    <alphalimits unit="DEG"> <min> -10.0 </min> <max> 20.0 </max> </alphalimits>
    <!-- The book's constants, declared once as properties (read back by tests and by the
         plant's model terms).  All from [BM] Appendix E unless marked. -->
    <property value="0.28">     aero/book/C_L_0 </property>
    <property value="3.45">     aero/book/C_L_alpha </property>
    <property value="0.0">      aero/book/C_L_q </property>
    <property value="-0.36">    aero/book/C_L_delta_e </property>
    <property value="50.0">     aero/book/M </property>          <!-- stall blending rate -->
    <property value="0.4712">   aero/book/alpha0 </property>     <!-- stall angle, rad -->
    <property value="0.03">     aero/book/C_D_0 </property>      <!-- linear model only, unused -->
    <property value="0.30">     aero/book/C_D_alpha </property>  <!-- linear model only, unused -->
    <property value="0.0437">   aero/book/C_D_p </property>      <!-- parasitic drag of the polar -->
    <property value="0.0">      aero/book/C_D_q </property>
    <property value="0.0">      aero/book/C_D_delta_e </property>
    <property value="0.9">      aero/book/e </property>          <!-- Oswald efficiency -->
    <property value="-0.02338"> aero/book/C_m_0 </property>
    <property value="-0.38">    aero/book/C_m_alpha </property>
    <property value="-3.6">     aero/book/C_m_q </property>
    <property value="-0.5">     aero/book/C_m_delta_e </property>
    <property value="0.0">      aero/book/C_Y_0 </property>
    <property value="-0.98">    aero/book/C_Y_beta </property>
    <property value="0.0">      aero/book/C_Y_p </property>
    <property value="0.0">      aero/book/C_Y_r </property>
    <property value="0.0">      aero/book/C_Y_delta_a </property>
    <property value="-0.17">    aero/book/C_Y_delta_r </property>
    <property value="0.0">      aero/book/C_ell_0 </property>
    <property value="-0.12">    aero/book/C_ell_beta </property>
    <property value="-0.26">    aero/book/C_ell_p </property>
    <property value="0.14">     aero/book/C_ell_r </property>
    <property value="0.08">     aero/book/C_ell_delta_a </property>
    <property value="0.105">    aero/book/C_ell_delta_r </property>
    <property value="0.0">      aero/book/C_n_0 </property>
    <property value="0.25">     aero/book/C_n_beta </property>
    <property value="0.022">    aero/book/C_n_p </property>
    <property value="-0.35">    aero/book/C_n_r </property>
    <property value="0.06">     aero/book/C_n_delta_a </property>
    <property value="-0.032">   aero/book/C_n_delta_r </property>
    <property value="1.2682">   aero/book/rho-kgpm3 </property>  <!-- the book's air density -->

    <!-- [BM-4] stall blending sigma(alpha) =
           (1 + exp(-M (alpha - alpha0)) + exp(M (alpha + alpha0)))
           / ((1 + exp(-M (alpha - alpha0))) (1 + exp(M (alpha + alpha0)))) -->
    <function name="aero/book/exp-minus">
      <exp> <product> <value> -1.0 </value> <property> aero/book/M </property>
        <difference> <property> aero/alpha-rad </property> <property> aero/book/alpha0 </property> </difference>
      </product> </exp>
    </function>
    <function name="aero/book/exp-plus">
      <exp> <product> <property> aero/book/M </property>
        <sum> <property> aero/alpha-rad </property> <property> aero/book/alpha0 </property> </sum>
      </product> </exp>
    </function>
    <function name="aero/book/sigma">
      <quotient>
        <sum> <value> 1.0 </value> <property> aero/book/exp-minus </property> <property> aero/book/exp-plus </property> </sum>
        <product>
          <sum> <value> 1.0 </value> <property> aero/book/exp-minus </property> </sum>
          <sum> <value> 1.0 </value> <property> aero/book/exp-plus </property> </sum>
        </product>
      </quotient>
    </function>
    <!-- attached-flow lift C_L_0 + C_L_alpha alpha -->
    <function name="aero/book/C_L_lin">
      <sum> <property> aero/book/C_L_0 </property>
        <product> <property> aero/book/C_L_alpha </property> <property> aero/alpha-rad </property> </product>
      </sum>
    </function>
    <!-- [BM-4] C_L(alpha) = (1 - sigma) (C_L_0 + C_L_alpha alpha) + sigma 2 sign(alpha) sin^2(alpha) cos(alpha) -->
    <function name="aero/book/C_L_alpha_blend">
      <sum>
        <product> <difference> <value> 1.0 </value> <property> aero/book/sigma </property> </difference>
          <property> aero/book/C_L_lin </property> </product>
        <product> <property> aero/book/sigma </property> <value> 2.0 </value>
          <sign> <property> aero/alpha-rad </property> </sign>
          <pow> <sin> <property> aero/alpha-rad </property> </sin> <value> 2.0 </value> </pow>
          <cos> <property> aero/alpha-rad </property> </cos> </product>
      </sum>
    </function>

    <axis name="LIFT">
      <function name="aero/force/lift_alpha">
        <description> Lift due to alpha, [BM-4] with stall blending </description>
        <product> <property> aero/qbar-area </property> <property> aero/book/C_L_alpha_blend </property> </product>
      </function>
      <function name="aero/force/lift_q">
        <description> Lift due to pitch rate (C_L_q = 0 in [BM]) </description>
        <product> <property> aero/qbar-area </property> <property> aero/book/C_L_q </property>
          <property> aero/ci2vel </property> <property> velocities/q-aero-rad_sec </property> </product>
      </function>
      <function name="aero/force/lift_de">
        <description> Lift due to elevator </description>
        <product> <property> aero/qbar-area </property> <property> aero/book/C_L_delta_e </property>
          <property> fcs/elevator-pos-rad </property> </product>
      </function>
    </axis>

    <axis name="DRAG">
      <!-- [BM-4] drag polar C_D = C_D_p + (C_L_0 + C_L_alpha alpha)^2 / (pi e AR), AR = b^2 / S -->
      <function name="aero/force/drag_polar">
        <description> Drag polar </description>
        <product> <property> aero/qbar-area </property>
          <sum> <property> aero/book/C_D_p </property>
            <quotient>
              <pow> <property> aero/book/C_L_lin </property> <value> 2.0 </value> </pow>
              <product> <pi/> <property> aero/book/e </property>
                <quotient> <pow> <property> metrics/bw-ft </property> <value> 2.0 </value> </pow>
                  <property> metrics/Sw-sqft </property> </quotient>
              </product>
            </quotient>
          </sum>
        </product>
      </function>
      <function name="aero/force/drag_q">
        <description> Drag due to pitch rate (C_D_q = 0 in [BM]) </description>
        <product> <property> aero/qbar-area </property> <property> aero/book/C_D_q </property>
          <property> aero/ci2vel </property> <property> velocities/q-aero-rad_sec </property> </product>
      </function>
      <function name="aero/force/drag_de">
        <description> Drag due to elevator (C_D_delta_e = 0 in [BM]) </description>
        <product> <property> aero/qbar-area </property> <property> aero/book/C_D_delta_e </property>
          <property> fcs/elevator-pos-rad </property> </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side">
        <description> Side force: C_Y_0 + C_Y_beta beta + C_Y_p p b/2V + C_Y_r r b/2V + C_Y_da da + C_Y_dr dr </description>
        <product> <property> aero/qbar-area </property>
          <sum>
            <property> aero/book/C_Y_0 </property>
            <product> <property> aero/book/C_Y_beta </property> <property> aero/beta-rad </property> </product>
            <product> <property> aero/book/C_Y_p </property> <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property> </product>
            <product> <property> aero/book/C_Y_r </property> <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property> </product>
            <product> <property> aero/book/C_Y_delta_a </property> <property> fcs/aileron-pos-rad </property> </product>
            <product> <property> aero/book/C_Y_delta_r </property> <property> fcs/rudder-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll">
        <description> Rolling moment: q S b (C_ell_0 + C_ell_beta beta + C_ell_p p b/2V + C_ell_r r b/2V + C_ell_da da + C_ell_dr dr) </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <sum>
            <property> aero/book/C_ell_0 </property>
            <product> <property> aero/book/C_ell_beta </property> <property> aero/beta-rad </property> </product>
            <product> <property> aero/book/C_ell_p </property> <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property> </product>
            <product> <property> aero/book/C_ell_r </property> <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property> </product>
            <product> <property> aero/book/C_ell_delta_a </property> <property> fcs/aileron-pos-rad </property> </product>
            <product> <property> aero/book/C_ell_delta_r </property> <property> fcs/rudder-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch">
        <description> Pitching moment: q S c (C_m_0 + C_m_alpha alpha + C_m_q q c/2V + C_m_de de) </description>
        <product> <property> aero/qbar-area </property> <property> metrics/cbarw-ft </property>
          <sum>
            <property> aero/book/C_m_0 </property>
            <product> <property> aero/book/C_m_alpha </property> <property> aero/alpha-rad </property> </product>
            <product> <property> aero/book/C_m_q </property> <property> aero/ci2vel </property> <property> velocities/q-aero-rad_sec </property> </product>
            <product> <property> aero/book/C_m_delta_e </property> <property> fcs/elevator-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw">
        <description> Yawing moment: q S b (C_n_0 + C_n_beta beta + C_n_p p b/2V + C_n_r r b/2V + C_n_da da + C_n_dr dr) </description>
        <product> <property> aero/qbar-area </property> <property> metrics/bw-ft </property>
          <sum>
            <property> aero/book/C_n_0 </property>
            <product> <property> aero/book/C_n_beta </property> <property> aero/beta-rad </property> </product>
            <product> <property> aero/book/C_n_p </property> <property> aero/bi2vel </property> <property> velocities/p-aero-rad_sec </property> </product>
            <product> <property> aero/book/C_n_r </property> <property> aero/bi2vel </property> <property> velocities/r-aero-rad_sec </property> </product>
            <product> <property> aero/book/C_n_delta_a </property> <property> fcs/aileron-pos-rad </property> </product>
            <product> <property> aero/book/C_n_delta_r </property> <property> fcs/rudder-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
