<edges>
  <edge id="w_in" from="W" to="C" numLanes="1" speed="13.89"/>
  <edge id="c_w" from="C" to="W" numLanes="1" speed="13.89"/>
  <edge id="e_in" from="E" to="C" numLanes="1" speed="13.89"/>
  <edge id="c_e" from="C" to="E" numLanes="1" speed="13.89"/>
  <edge id="n_in" from="N" to="C" numLanes="1" speed="13.89"/>
  <edge id="c_n" from="C" to="N" numLanes="1" speed="13.89"/>
  <edge id="s_in" from="S" to="C" numLanes="1" speed="13.89"/>
  <edge id="c_s" from="C" to="S" numLanes="1" speed="13.89"/>
</edges>
