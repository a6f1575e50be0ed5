<routes>
  <!-- A car broken down in the right lane of the stretch with a passing lane: it never moves
       again. A car that keeps its lane waits behind it for good (SUMO teleports it after
       300 s of jam); a driver passes it on the left. -->
  <vehicle id="broken" depart="0" departPos="200" departLane="0" departSpeed="0">
    <route edges="bc cd"/>
    <stop lane="bc_0" endPos="200" duration="100000"/>
  </vehicle>
</routes>
