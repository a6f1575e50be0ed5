<routes>
  <!-- Someone timed to be on the crossing when a car that does not stop gets there, then
       random pedestrians (the seed changes them). -->
  <person id="timed" depart="9"><walk edges="foot_s foot_n"/></person>
  <personFlow id="walkers" begin="0" end="300" probability="0.03"><walk edges="foot_s foot_n"/></personFlow>
</routes>
