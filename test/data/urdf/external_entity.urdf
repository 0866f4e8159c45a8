<?xml version="1.0"?>
<!-- The entity points at a file whose content must never appear anywhere (the test writes it). -->
<!DOCTYPE robot [
  <!ENTITY secret SYSTEM "SECRET_PATH">
]>
<robot name="leak">
  <link name="a"/>
  <link name="&secret;"/>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>
</robot>
