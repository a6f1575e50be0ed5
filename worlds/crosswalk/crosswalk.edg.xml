<edges>
  <edge id="w_in" from="W" to="C" numLanes="1" speed="13.89" sidewalkWidth="2"/>
  <edge id="e_out" from="C" to="E" numLanes="1" speed="13.89" sidewalkWidth="2"/>
  <edge id="e_in" from="E" to="C" numLanes="1" speed="13.89" sidewalkWidth="2"/>
  <edge id="w_out" from="C" to="W" numLanes="1" speed="13.89" sidewalkWidth="2"/>
  <edge id="foot_s" from="PS" to="C" numLanes="1" speed="2" allow="pedestrian" width="2"/>
  <edge id="foot_n" from="C" to="PN" numLanes="1" speed="2" allow="pedestrian" width="2"/>
</edges>
