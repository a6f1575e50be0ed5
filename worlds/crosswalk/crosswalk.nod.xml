<!-- A crosswalk in the middle of a street: footpaths from the south and to the north meet it. -->
<nodes>
  <node id="W" x="-200" y="0"/>
  <node id="C" x="0" y="0" type="priority"/>
  <node id="E" x="200" y="0"/>
  <node id="PS" x="0" y="-20"/>
  <node id="PN" x="0" y="20"/>
</nodes>
