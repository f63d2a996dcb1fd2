<?xml version="1.0" encoding="UTF-8"?>
<!-- highway: lane connections around the interchanges (the acceleration lane has none: it ends).
     Written by `python -m sumo_scenarios.layout` from HIGHWAY in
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
    <connection from="A4" to="A5" fromLane="0" toLane="1"/>
    <connection from="A4" to="A5" fromLane="1" toLane="2"/>
    <connection from="A4" to="A5" fromLane="2" toLane="3"/>
    <connection from="A5" to="A6" fromLane="1" toLane="0"/>
    <connection from="A5" to="A6" fromLane="2" toLane="1"/>
    <connection from="A5" to="A6" fromLane="3" toLane="2"/>
    <connection from="A5" to="A_off2" fromLane="0" toLane="0"/>
    <connection from="A6" to="A7" fromLane="0" toLane="1"/>
    <connection from="A6" to="A7" fromLane="1" toLane="2"/>
    <connection from="A6" to="A7" fromLane="2" toLane="3"/>
    <connection from="A_on2" to="A7" fromLane="0" toLane="0"/>
    <connection from="A7" to="A8" fromLane="1" toLane="0"/>
    <connection from="A7" to="A8" fromLane="2" toLane="1"/>
    <connection from="A7" to="A8" fromLane="3" toLane="2"/>
    <connection from="A_off2" to="A_local2" fromLane="0" toLane="0"/>
    <connection from="A_local2" to="A_on2" fromLane="0" toLane="0"/>
    <connection from="B1" to="B2" fromLane="0" toLane="1"/>
    <connection from="B1" to="B2" fromLane="1" toLane="2"/>
    <connection from="B1" to="B2" fromLane="2" toLane="3"/>
    <connection from="B2" to="B3" fromLane="1" toLane="0"/>
    <connection from="B2" to="B3" fromLane="2" toLane="1"/>
    <connection from="B2" to="B3" fromLane="3" toLane="2"/>
    <connection from="B2" to="B_off1" fromLane="0" toLane="0"/>
    <connection from="B3" to="B4" fromLane="0" toLane="1"/>
    <connection from="B3" to="B4" fromLane="1" toLane="2"/>
    <connection from="B3" to="B4" fromLane="2" toLane="3"/>
    <connection from="B_on1" to="B4" fromLane="0" toLane="0"/>
    <connection from="B4" to="B5" fromLane="1" toLane="0"/>
    <connection from="B4" to="B5" fromLane="2" toLane="1"/>
    <connection from="B4" to="B5" fromLane="3" toLane="2"/>
    <connection from="B_off1" to="B_local1" fromLane="0" toLane="0"/>
    <connection from="B_local1" to="B_on1" fromLane="0" toLane="0"/>
    <connection from="B5" to="B6" fromLane="0" toLane="1"/>
    <connection from="B5" to="B6" fromLane="1" toLane="2"/>
    <connection from="B5" to="B6" fromLane="2" toLane="3"/>
    <connection from="B6" to="B7" fromLane="1" toLane="0"/>
    <connection from="B6" to="B7" fromLane="2" toLane="1"/>
    <connection from="B6" to="B7" fromLane="3" toLane="2"/>
    <connection from="B6" to="B_off2" fromLane="0" toLane="0"/>
    <connection from="B7" to="B8" fromLane="0" toLane="1"/>
    <connection from="B7" to="B8" fromLane="1" toLane="2"/>
    <connection from="B7" to="B8" fromLane="2" toLane="3"/>
    <connection from="B_on2" to="B8" fromLane="0" toLane="0"/>
    <connection from="B8" to="B9" fromLane="1" toLane="0"/>
    <connection from="B8" to="B9" fromLane="2" toLane="1"/>
    <connection from="B8" to="B9" fromLane="3" toLane="2"/>
    <connection from="B_off2" to="B_local2" fromLane="0" toLane="0"/>
    <connection from="B_local2" to="B_on2" fromLane="0" toLane="0"/>
</connections>
