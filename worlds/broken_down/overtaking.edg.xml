<edges>
  <edge id="ab" from="A" to="B" numLanes="1" speed="13.89"/>
  <edge id="bc" from="B" to="C" numLanes="2" speed="13.89"/>
  <edge id="cd" from="C" to="D" numLanes="1" speed="13.89"/>
</edges>
