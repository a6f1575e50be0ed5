<!-- A four-arm roundabout (radius 20 m); the ego enters from the west and leaves east. -->
<nodes>
  <node id="W" x="-200" y="0"/>
  <node id="E" x="200" y="0"/>
  <node id="N" x="0" y="200"/>
  <node id="S" x="0" y="-200"/>
  <node id="RW" x="-20" y="0" type="priority"/>
  <node id="RE" x="20" y="0" type="priority"/>
  <node id="RN" x="0" y="20" type="priority"/>
  <node id="RS" x="0" y="-20" type="priority"/>
</nodes>
