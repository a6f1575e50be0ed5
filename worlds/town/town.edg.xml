<edges>
  <!-- the main street (40 km/h), minor at J1 and J2 -->
  <edge id="main1" from="A" to="J1" numLanes="1" speed="11.11" priority="1"/>
  <edge id="main2" from="J1" to="J2" numLanes="1" speed="11.11" priority="1"/>
  <edge id="main3" from="J2" to="C" numLanes="1" speed="11.11" priority="1" sidewalkWidth="2"/>
  <edge id="main3r" from="C" to="J2" numLanes="1" speed="11.11" priority="1" sidewalkWidth="2"/>
  <edge id="main4" from="C" to="J3" numLanes="1" speed="11.11" priority="1" sidewalkWidth="2"/>
  <edge id="main4r" from="J3" to="C" numLanes="1" speed="11.11" priority="1" sidewalkWidth="2"/>
  <edge id="main5" from="J3" to="RW" numLanes="1" speed="11.11" priority="1"/>
  <edge id="main5r" from="RW" to="J3" numLanes="1" speed="11.11" priority="1"/>
  <edge id="main6" from="RE" to="B" numLanes="1" speed="11.11" priority="1"/>
  <edge id="main6r" from="B" to="RE" numLanes="1" speed="11.11" priority="1"/>
  <!-- the country road (50 km/h) with its passing lane -->
  <edge id="country" from="B" to="Z" numLanes="2" speed="13.89" priority="1"/>
  <edge id="country_end" from="Z" to="D" numLanes="1" speed="13.89" priority="1"/>
  <!-- cross streets, major at J1 and J2 -->
  <edge id="n1" from="N1" to="J1" numLanes="1" speed="11.11" priority="3"/>
  <edge id="s1" from="J1" to="S1" numLanes="1" speed="11.11" priority="3"/>
  <edge id="s2" from="S2" to="J2" numLanes="1" speed="11.11" priority="3"/>
  <edge id="n2" from="J2" to="N2" numLanes="1" speed="11.11" priority="3"/>
  <edge id="n3in" from="N3" to="J3" numLanes="1" speed="11.11" priority="2"/>
  <edge id="n3out" from="J3" to="N3" numLanes="1" speed="11.11" priority="2"/>
  <edge id="s3in" from="S3" to="J3" numLanes="1" speed="11.11" priority="2"/>
  <edge id="s3out" from="J3" to="S3" numLanes="1" speed="11.11" priority="2"/>
  <edge id="n4in" from="N4" to="RN" numLanes="1" speed="11.11" priority="1"/>
  <edge id="n4out" from="RN" to="N4" numLanes="1" speed="11.11" priority="1"/>
  <edge id="s4in" from="S4" to="RS" numLanes="1" speed="11.11" priority="1"/>
  <edge id="s4out" from="RS" to="S4" numLanes="1" speed="11.11" priority="1"/>
  <!-- footpaths to the crosswalk -->
  <edge id="foot_s" from="PS" to="C" numLanes="1" speed="2" allow="pedestrian" width="2"/>
  <edge id="foot_n" from="C" to="PN" numLanes="1" speed="2" allow="pedestrian" width="2"/>
  <!-- the roundabout, counter-clockwise -->
  <edge id="ring_ws" from="RW" to="RS" numLanes="1" speed="8.33" priority="2" shape="980,0 985.9,-14.1 1000,-20"/>
  <edge id="ring_se" from="RS" to="RE" numLanes="1" speed="8.33" priority="2" shape="1000,-20 1014.1,-14.1 1020,0"/>
  <edge id="ring_en" from="RE" to="RN" numLanes="1" speed="8.33" priority="2" shape="1020,0 1014.1,14.1 1000,20"/>
  <edge id="ring_nw" from="RN" to="RW" numLanes="1" speed="8.33" priority="2" shape="1000,20 985.9,14.1 980,0"/>
  <roundabout nodes="RW RS RE RN" edges="ring_ws ring_se ring_en ring_nw"/>
</edges>
