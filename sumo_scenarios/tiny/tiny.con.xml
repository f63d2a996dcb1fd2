<?xml version="1.0" encoding="UTF-8"?>
<!-- tiny: lane connections around the interchanges (the acceleration lane has none: it ends).
     Written by `python -m sumo_scenarios.layout` from TINY in
     sumo_scenarios/layout.py: edit the parameters there, not this file. -->

<connections>
    <connection from="A0" to="A1" fromLane="0" toLane="1"/>
    <connection from="A0" to="A1" fromLane="1" toLane="2"/>
    <connection from="A0" to="A1" fromLane="2" toLane="3"/>
    <connection from="A1" to="A2" fromLane="1" toLane="0"/>
    <connection from="A1" to="A2" fromLane="2" toLane="1"/>
    <connection from="A1" to="A2" fromLane="3" toLane="2"/>
    <connection from="A1" to="A_off1" fromLane="0" toLane="0"/>
    <connection from="A2" to="A3" fromLane="0" toLane="1"/>
    <connection from="A2" to="A3" fromLane="1" toLane="2"/>
    <connection from="A2" to="A3" fromLane="2" toLane="3"/>
    <connection from="A_on1" to="A3" fromLane="0" toLane="0"/>
    <connection from="A3" to="A4" fromLane="1" toLane="0"/>
    <connection from="A3" to="A4" fromLane="2" toLane="1"/>
    <connection from="A3" to="A4" fromLane="3" toLane="2"/>
    <connection from="A_off1" to="A_local1" fromLane="0" toLane="0"/>
    <connection from="A_local1" to="A_on1" fromLane="0" toLane="0"/>
</connections>
