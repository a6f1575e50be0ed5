<edges>
  <edge id="w_in" from="W" to="RW" numLanes="1" speed="13.89" priority="1"/>
  <edge id="w_out" from="RW" to="W" numLanes="1" speed="13.89" priority="1"/>
  <edge id="e_in" from="E" to="RE" numLanes="1" speed="13.89" priority="1"/>
  <edge id="e_out" from="RE" to="E" numLanes="1" speed="13.89" priority="1"/>
  <edge id="n_in" from="N" to="RN" numLanes="1" speed="13.89" priority="1"/>
  <edge id="n_out" from="RN" to="N" numLanes="1" speed="13.89" priority="1"/>
  <edge id="s_in" from="S" to="RS" numLanes="1" speed="13.89" priority="1"/>
  <edge id="s_out" from="RS" to="S" numLanes="1" speed="13.89" priority="1"/>
  <!-- the ring, counter-clockwise (right-hand traffic), curved through the quarter points -->
  <edge id="ring_ws" from="RW" to="RS" numLanes="1" speed="8.33" priority="2" shape="-20,0 -14.1,-14.1 0,-20"/>
  <edge id="ring_se" from="RS" to="RE" numLanes="1" speed="8.33" priority="2" shape="0,-20 14.1,-14.1 20,0"/>
  <edge id="ring_en" from="RE" to="RN" numLanes="1" speed="8.33" priority="2" shape="20,0 14.1,14.1 0,20"/>
  <edge id="ring_nw" from="RN" to="RW" numLanes="1" speed="8.33" priority="2" shape="0,20 -14.1,14.1 -20,0"/>
  <roundabout nodes="RW RS RE RN" edges="ring_ws ring_se ring_en ring_nw"/>
</edges>
