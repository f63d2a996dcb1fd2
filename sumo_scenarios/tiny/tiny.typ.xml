<?xml version="1.0" encoding="UTF-8"?>
<!-- tiny: road types.
     Written by `python -m sumo_scenarios.layout` from TINY in
     sumo_scenarios/layout.py: edit the parameters there, not this file. -->

<types>
    <type id="highway" priority="3" numLanes="3" speed="22.22" width="3.5" disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>
    <type id="ramp" priority="2" numLanes="1" speed="13.89" width="3.5" disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>
    <type id="local" priority="1" numLanes="1" speed="11.11" width="3.5" disallow="pedestrian bicycle moped" oneway="true" spreadType="right"/>
</types>
