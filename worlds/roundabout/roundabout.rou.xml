<routes>
  <!-- One car timed to circulate past the ego's entry when a car that does not yield gets
       there, random traffic from the north arm around to the west and south. -->
  <route id="north_south" edges="n_in ring_nw ring_ws s_out"/>
  <route id="east_west" edges="e_in ring_en ring_nw w_out"/>
  <vehicle id="timed" depart="6" route="north_south" departSpeed="max"/>
  <!-- and one that arrives while a slow, careful ego is still entering -->
  <vehicle id="late" depart="10" route="north_south" departSpeed="max"/>
  <flow id="from_north" begin="0" end="300" probability="0.08" route="north_south" departSpeed="max"/>
  <flow id="from_east" begin="0" end="300" probability="0.06" route="east_west" departSpeed="max"/>
</routes>
