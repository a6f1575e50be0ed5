<routes>
  <!-- A tractor ahead of the ego, slow enough to be worth passing. -->
  <vType id="tractor" maxSpeed="5" length="6" color="0,160,0"/>
  <vehicle id="tractor" type="tractor" depart="0" departPos="60" departLane="0" departSpeed="max">
    <route edges="bc cd"/>
  </vehicle>
  <flow id="others" begin="30" end="300" probability="0.02" from="ab" to="cd" departSpeed="max"/>
</routes>
