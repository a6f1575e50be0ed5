<connections>
  <!-- the crosswalk across both directions of the main street, east of C -->
  <crossing node="C" edges="main4 main4r" priority="true"/>
</connections>
