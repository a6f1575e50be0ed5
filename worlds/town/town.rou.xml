<routes>
  <!-- SUMO's own traffic: cross streets, signal, roundabout, pedestrians, a tractor on the
       country road. Probabilities, so each seed makes different traffic. -->
  <vType id="tractor" maxSpeed="5" length="6" color="0,160,0"/>
  <flow id="j1_cross" begin="0" end="400" probability="0.10" from="n1" to="s1" departSpeed="max"/>
  <flow id="j2_cross" begin="0" end="400" probability="0.10" from="s2" to="n2" departSpeed="max"/>
  <flow id="j3_south" begin="0" end="400" probability="0.08" from="n3in" to="s3out" departSpeed="max"/>
  <flow id="j3_north" begin="0" end="400" probability="0.08" from="s3in" to="n3out" departSpeed="max"/>
  <flow id="ring_ns" begin="0" end="400" probability="0.06" from="n4in" to="s4out" departSpeed="max"/>
  <flow id="ring_sw" begin="0" end="400" probability="0.04" from="s4in" to="main5r" departSpeed="max"/>
  <flow id="back_west" begin="0" end="400" probability="0.03" from="main6r" to="main3r" departSpeed="max"/>
  <personFlow id="walkers" begin="0" end="400" probability="0.03"><walk edges="foot_s foot_n"/></personFlow>
  <personFlow id="walkers_south" begin="0" end="400" probability="0.02"><walk edges="foot_n foot_s"/></personFlow>
  <vehicle id="tractor" type="tractor" depart="150" departLane="0" departSpeed="max">
    <route edges="country country_end"/>
  </vehicle>
</routes>
