<!-- A small town along one main street, west to east: a stop sign (J1), a give-way (J2), a
     crosswalk in the street (C), a signalised crossroads (J3), a roundabout (R*), then a
     country road with a passing lane (B to Z) where a tractor drives. -->
<nodes>
  <node id="A" x="0" y="0"/>
  <node id="J1" x="250" y="0" type="priority_stop"/>
  <node id="N1" x="250" y="150"/>
  <node id="S1" x="250" y="-150"/>
  <node id="J2" x="450" y="0" type="priority"/>
  <node id="N2" x="450" y="150"/>
  <node id="S2" x="450" y="-150"/>
  <node id="C" x="600" y="0" type="priority"/>
  <node id="PS" x="600" y="-25"/>
  <node id="PN" x="600" y="25"/>
  <node id="J3" x="800" y="0" type="traffic_light"/>
  <node id="N3" x="800" y="200"/>
  <node id="S3" x="800" y="-200"/>
  <node id="RW" x="980" y="0" type="priority"/>
  <node id="RS" x="1000" y="-20" type="priority"/>
  <node id="RE" x="1020" y="0" type="priority"/>
  <node id="RN" x="1000" y="20" type="priority"/>
  <node id="N4" x="1000" y="200"/>
  <node id="S4" x="1000" y="-200"/>
  <node id="B" x="1150" y="0" type="priority"/>
  <node id="Z" x="1850" y="0" type="zipper"/>
  <node id="D" x="2050" y="0"/>
</nodes>
