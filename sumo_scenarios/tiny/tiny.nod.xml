<?xml version="1.0" encoding="UTF-8"?>
<!-- tiny: junctions (carriageway A counter-clockwise outside, B clockwise inside).
     Written by `python -m sumo_scenarios.layout` from TINY in
     sumo_scenarios/layout.py: edit the parameters there, not this file. -->

<nodes>
    <node id="A0" x="-11.14" y="-50.79" type="priority"/>
    <node id="A1" x="27.93" y="-59.36" type="priority"/>
    <node id="A2" x="76.77" y="-70.08" type="priority"/>
    <node id="A3" x="216.42" y="-29.74" type="priority"/>
    <node id="A4" x="199.78" y="56.13" type="priority"/>
    <node id="A5" x="-11.14" y="50.79" type="priority"/>
    <node id="A_x1a" x="134.59" y="-107.36" type="priority"/>
    <node id="A_x1b" x="186.73" y="-96.81" type="priority"/>
    <node id="B0" x="-10.29" y="-46.89" type="priority"/>
    <node id="B1" x="-10.29" y="46.89" type="priority"/>
</nodes>
