<routes>
  <!-- A tractor ahead of the ego, slow enough to be worth passing, and oncoming traffic on
       the lane the ego would pass in (the seed changes it). -->
  <vType id="tractor" maxSpeed="5" length="6" color="0,160,0"/>
  <vehicle id="tractor" type="tractor" depart="0" departPos="60" departLane="0" departSpeed="max">
    <route edges="bc cd"/>
  </vehicle>
  <!-- An oncoming car about 200 m ahead when the ego first reaches the tractor: too close
       to pass in front of; a car that pulls out then meets it head-on. -->
  <vehicle id="oncoming_timed" depart="5" departPos="229" departSpeed="max">
    <route edges="cb ba"/>
  </vehicle>
  <flow id="oncoming" begin="0" end="300" probability="0.04" from="dc" to="ba" departSpeed="max"/>
</routes>
