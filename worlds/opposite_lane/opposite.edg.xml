<edges>
  <edge id="ab" from="A" to="B" numLanes="1" speed="13.89"/>
  <edge id="ba" from="B" to="A" numLanes="1" speed="13.89"/>
  <edge id="bc" from="B" to="C" numLanes="1" speed="13.89"><neigh lane="cb_0"/></edge>
  <edge id="cb" from="C" to="B" numLanes="1" speed="13.89"><neigh lane="bc_0"/></edge>
  <edge id="cd" from="C" to="D" numLanes="1" speed="13.89"/>
  <edge id="dc" from="D" to="C" numLanes="1" speed="13.89"/>
</edges>
