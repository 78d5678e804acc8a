<?xml version="1.0"?>
<package format="2">
  <name>seven_dof_arm</name>
  <version>0.1.0</version>
  <description>A 7-DoF example arm as public robot descriptions write it: STL meshes behind
    package:// URIs and a two-finger gripper coupled by a URDF mimic joint.</description>
  <maintainer email="drake-manifold@example.org">drake-manifold developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
