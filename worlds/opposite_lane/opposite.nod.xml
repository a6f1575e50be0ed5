<!-- A two-way country road, one lane each way: passing on the opposite lane is allowed on the
     700 m between B and C (the edges say their lanes are neighbours), not before or after. -->
<nodes>
  <node id="A" x="0" y="0"/>
  <node id="B" x="100" y="0" type="priority"/>
  <node id="C" x="800" y="0" type="priority"/>
  <node id="D" x="1000" y="0"/>
</nodes>
