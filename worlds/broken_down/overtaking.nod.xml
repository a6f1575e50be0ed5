<!-- A country road: one lane, then a 700 m stretch with a passing lane, then one lane again. -->
<nodes>
  <node id="A" x="0" y="0"/>
  <node id="B" x="100" y="0" type="priority"/>
  <node id="C" x="800" y="0" type="zipper"/>
  <node id="D" x="1000" y="0"/>
</nodes>
