<!-- A crossroads of type allway_stop: the ego comes from the west on the minor road, SUMO's cars
     cross it north to south on the major road. -->
<nodes>
  <node id="W" x="-200" y="0"/>
  <node id="J" x="0" y="0" type="allway_stop"/>
  <node id="E" x="200" y="0"/>
  <node id="N" x="0" y="200"/>
  <node id="S" x="0" y="-200"/>
</nodes>
