<?xml version="1.0" encoding="UTF-8"?>
<!-- highway: road types.
     Written by `python -m sumo_scenarios.layout` from HIGHWAY in
     sumo_scenarios/layout.py: edit the parameters there, not this file. -->

<types>
    <type id="highway" priority="3" numLanes="3" speed="33.33" width="3.5" disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>
    <type id="ramp" priority="2" numLanes="1" speed="16.67" width="3.5" disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>
    <type id="local" priority="1" numLanes="1" speed="13.89" width="3.5" disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>
</types>
