<edges>
  <edge id="w_in" from="W" to="X" numLanes="1" speed="13.89"/>
  <edge id="e_out" from="X" to="E" numLanes="1" speed="13.89"/>
  <edge id="rail_in" from="N" to="X" numLanes="1" speed="25" allow="rail"/>
  <edge id="rail_out" from="X" to="S" numLanes="1" speed="25" allow="rail"/>
</edges>
