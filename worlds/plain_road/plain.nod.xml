<!-- A road with a bend and nothing to obey: the car only follows its path. -->
<nodes>
  <node id="A" x="0" y="0"/>
  <node id="B" x="150" y="0" type="priority"/>
  <node id="C" x="250" y="80"/>
</nodes>
