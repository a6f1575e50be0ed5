<routes>
  <flow id="cross" begin="0" end="300" probability="0.15" from="n_in" to="s_out" departSpeed="max"/>
</routes>
