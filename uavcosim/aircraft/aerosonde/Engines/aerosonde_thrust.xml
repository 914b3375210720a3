<?xml version="1.0"?>
<!--
  Direct thruster of the Aerosonde model (uavcosim): JSBSim's "direct" thruster turns the value
  its engine hands over into thrust unchanged (see aerosonde_motor.xml).
-->
<direct name="aerosonde_thrust">
</direct>
