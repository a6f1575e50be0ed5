<nodes>
  <node id="W" x="-300" y="0"/>
  <node id="X" x="0" y="0" type="rail_crossing"/>
  <node id="E" x="300" y="0"/>
  <node id="N" x="0" y="300"/>
  <node id="S" x="0" y="-300"/>
</nodes>
