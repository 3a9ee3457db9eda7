<?xml version="1.0"?>
<!-- rule: malformed XML gives the line of the parse error
     tip: tool
     expect: line 9, column 4: malformed XML (mismatched tag)
-->
<robot name="bad">
  <link name="base">
    <inertial>
  </link>
</robot>
