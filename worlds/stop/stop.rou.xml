<routes>
  <!-- One car timed to reach the crossroads with the ego when the ego does not stop, then
       random traffic on the major road (the seed changes it). -->
  <route id="major" edges="n_in s_out"/>
  <vehicle id="timed" depart="10.5" route="major" departSpeed="max"/>
  <flow id="cross" begin="0" end="300" probability="0.12" route="major" departSpeed="max"/>
</routes>
