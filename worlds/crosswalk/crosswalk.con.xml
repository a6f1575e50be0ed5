<connections>
  <!-- The crossing on the east side of the node: across both lanes of the street. -->
  <crossing node="C" edges="e_out e_in" priority="true"/>
</connections>
