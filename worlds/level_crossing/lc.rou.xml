<routes>
  <vType id="train" vClass="rail" length="60" maxSpeed="25"/>
  <vehicle id="train1" type="train" depart="8" departSpeed="max"><route edges="rail_in rail_out"/></vehicle>
</routes>
