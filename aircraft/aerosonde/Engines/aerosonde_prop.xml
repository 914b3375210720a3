<?xml version="1.0"?>
<!--
  Fixed-pitch propeller of the Aerosonde model (uavcosim, aircraft/aerosonde).

  Source: the propeller fit of McLain's propulsion addendum to Beard & McLain, "Small Unmanned
  Aircraft: Theory and Practice" (2012), as used by the book's supplement (parameter file of the
  Aerosonde):  D = 20 in (0.508 m),
      C_T(J) = 0.09357 - 0.06044 J - 0.1079 J^2          (thrust  T = rho n^2 D^4 C_T)
      C_Q(J) = 0.005230 + 0.004970 J - 0.01664 J^2       (torque  Q = rho n^2 D^5 C_Q)
  with the advance ratio J = V / (n D), n in rev/s.  JSBSim's C_POWER is defined by
  P = rho n^3 D^5 C_P and P = 2 pi n Q, hence C_P = 2 pi C_Q.  The tables below are those two
  polynomials sampled every 0.05 in J (tests/test_aircraft_aerosonde.py checks every row);
  beyond J ~ 0.69 thrust and beyond J ~ 0.73 power are negative (windmilling), as the fit says.
-->
<propeller name="aerosonde_prop">
  <!-- Estimate (the book gives none): thin-rod formula (1/12) m D^2 with an assumed blade mass of
       0.1 kg: (1/12) * 0.1 * 0.508^2 = 2.15e-3 kg m^2 (JSBSim's APC_18x8E.xml uses the same
       formula). It only sets how fast the rpm settles (tens of milliseconds). -->
  <ixx unit="KG*M2"> 2.15e-3 </ixx>
  <diameter unit="IN"> 20.0 </diameter>  <!-- 0.508 m, McLain addendum -->
  <numblades> 2 </numblades>             <!-- two-blade fixed-pitch (only used for output) -->
  <constspeed> 0 </constspeed>           <!-- fixed pitch -->

  <table name="C_THRUST" type="internal">
    <tableData>
        0.00    0.09357
        0.05    0.09028
        0.10    0.08645
        0.15    0.08208
        0.20    0.07717
        0.25    0.07172
        0.30    0.06573
        0.35    0.05920
        0.40    0.05213
        0.45    0.04452
        0.50    0.03638
        0.55    0.02769
        0.60    0.01846
        0.65    0.00870
        0.70   -0.00161
        0.75   -0.01245
        0.80   -0.02384
        0.85   -0.03576
        0.90   -0.04823
        0.95   -0.06123
        1.00   -0.07477
        1.05   -0.08885
        1.10   -0.10347
        1.15   -0.11863
        1.20   -0.13433
        1.25   -0.15057
        1.30   -0.16735
        1.35   -0.18467
        1.40   -0.20253
    </tableData>
  </table>

  <table name="C_POWER" type="internal">
    <tableData>
        0.00    0.03286
        0.05    0.03416
        0.10    0.03494
        0.15    0.03519
        0.20    0.03492
        0.25    0.03413
        0.30    0.03282
        0.35    0.03098
        0.40    0.02862
        0.45    0.02574
        0.50    0.02234
        0.55    0.01841
        0.60    0.01396
        0.65    0.00899
        0.70    0.00349
        0.75   -0.00253
        0.80   -0.00907
        0.85   -0.01613
        0.90   -0.02372
        0.95   -0.03183
        1.00   -0.04046
        1.05   -0.04962
        1.10   -0.05930
        1.15   -0.06950
        1.20   -0.08022
        1.25   -0.09147
        1.30   -0.10324
        1.35   -0.11553
        1.40   -0.12834
    </tableData>
  </table>
</propeller>
