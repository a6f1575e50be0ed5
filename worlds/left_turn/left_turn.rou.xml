<routes>
  <!-- Timed to meet the ego turning left across its lane. -->
  <vehicle id="oncoming" depart="66" departSpeed="max"><route edges="e_in c_w"/></vehicle>
</routes>
