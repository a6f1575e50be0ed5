<edges>
  <edge id="w_in" from="W" to="J" numLanes="1" speed="13.89"/>
  <edge id="e_out" from="J" to="E" numLanes="1" speed="13.89"/>
  <edge id="n_in" from="N" to="J" numLanes="1" speed="13.89"/>
  <edge id="s_out" from="J" to="S" numLanes="1" speed="13.89"/>
</edges>
