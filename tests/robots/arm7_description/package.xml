<?xml version="1.0"?>
<package format="2"><name>arm7_description</name><version>0.0.1</version><description>test arm</description><maintainer email="a@b.c">a</maintainer><license>BSD</license></package>
