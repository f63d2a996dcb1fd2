<?xml version="1.0" encoding="UTF-8"?>
<!-- highway: junctions (carriageway A counter-clockwise outside, B clockwise inside).
     Written by `python -m sumo_scenarios.layout` from HIGHWAY in
     sumo_scenarios/layout.py: edit the parameters there, not this file. -->

<nodes>
    <node id="A0" x="-28.50" y="-149.30" type="priority"/>
    <node id="A1" x="10.79" y="-156.80" type="priority"/>
    <node id="A2" x="128.66" y="-179.30" type="priority"/>
    <node id="A3" x="521.57" y="-254.30" type="priority"/>
    <node id="A4" x="718.02" y="-291.80" type="priority"/>
    <node id="A5" x="951.46" y="-261.28" type="priority"/>
    <node id="A6" x="1041.25" y="-181.67" type="priority"/>
    <node id="A7" x="1033.32" y="191.74" type="priority"/>
    <node id="A8" x="864.80" y="294.97" type="priority"/>
    <node id="A9" x="-28.50" y="149.30" type="priority"/>
    <node id="A_x1a" x="246.89" y="-253.28" type="priority"/>
    <node id="A_x1b" x="384.41" y="-279.53" type="priority"/>
    <node id="A_x2a" x="1144.60" y="-74.21" type="priority"/>
    <node id="A_x2b" x="1141.14" y="88.76" type="priority"/>
    <node id="B0" x="-27.75" y="-145.38" type="priority"/>
    <node id="B1" x="-27.75" y="145.38" type="priority"/>
    <node id="B2" x="26.61" y="155.75" type="priority"/>
    <node id="B3" x="144.42" y="178.96" type="priority"/>
    <node id="B4" x="535.80" y="255.56" type="priority"/>
    <node id="B5" x="732.81" y="290.56" type="priority"/>
    <node id="B6" x="731.52" y="-290.31" type="priority"/>
    <node id="B7" x="613.65" y="-267.81" type="priority"/>
    <node id="B8" x="220.74" y="-192.81" type="priority"/>
    <node id="B9" x="24.29" y="-155.31" type="priority"/>
    <node id="B_x1a" x="283.66" y="164.61" type="priority"/>
    <node id="B_x1b" x="413.41" y="191.67" type="priority"/>
    <node id="B_x2a" x="495.42" y="-193.83" type="priority"/>
    <node id="B_x2b" x="357.90" y="-167.58" type="priority"/>
</nodes>
