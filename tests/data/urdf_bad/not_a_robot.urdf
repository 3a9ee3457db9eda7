<?xml version="1.0"?>
<!-- rule: a document whose root element is not <robot> is refused
     tip: tool
     expect: the root element is <sdf>, a URDF needs <robot>
-->
<sdf version="1.6">
  <model name="arm"/>
</sdf>
