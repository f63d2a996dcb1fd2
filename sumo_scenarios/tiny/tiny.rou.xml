<?xml version="1.0" encoding="UTF-8"?>
<!-- tiny: 40 basic and 6 behaviour vehicles; every route is one lap repeated 1000 times.
     Written by `python -m sumo_scenarios.layout` from TINY in sumo_scenarios/layout.py:
     edit the parameters there, not this file. -->

<routes>
    <!-- basic: the background traffic (CARLA's "basic agents"). SUMO's default Krauss car-following
         with driver imperfection sigma=0.5 and LC2013 lane changing; heterogeneous desired speeds
         (speedFactor ~ N(1, 0.1) clipped to [0.2, 2]) so that faster vehicles overtake slower ones. -->
    <vType id="basic" vClass="passenger" length="4.6" width="1.9" minGap="2.5" accel="2.6" decel="4.5"
           emergencyDecel="9.0" sigma="0.5" tau="1.0" speedFactor="normc(1,0.1,0.2,2)"
           carFollowModel="Krauss" laneChangeModel="LC2013" color="0.85,0.75,0.2"/>
    <!-- behaviour: the egos (CARLA's "behaviour agents"), whose controls the dataset records.
         carFollowModel IDM (Treiber et al. 2000): smooth, deterministic accelerations with no random
         dawdling, so throttle/brake labels reflect the traffic, not noise; its parameters are
         a=accel, b=decel (comfortable), T=tau, s0=minGap, delta=4. They drive a little faster
         (speedFactor ~ N(1.1, 0.05)) and change lanes more actively than the background:
         lcSpeedGain=2 (overtake for smaller speed gains), lcKeepRight=2 (return right sooner),
         lcAssertive=1.5 (accept smaller gaps), so an ego's heading changes often. -->
    <vType id="behaviour" vClass="passenger" length="4.6" width="1.9" minGap="2.5" accel="2.0" decel="3.0"
           emergencyDecel="9.0" tau="1.2" delta="4" speedFactor="normc(1.1,0.05,0.9,1.3)"
           carFollowModel="IDM" laneChangeModel="LC2013" lcSpeedGain="2.0" lcKeepRight="2.0"
           lcAssertive="1.5" color="0.1,0.1,0.1"/>

    <route id="A_main" edges="A0 A1 A2 A3 A4 A5" repeat="1000"/>
    <route id="A_via1" edges="A0 A1 A_off1 A_local1 A_on1 A3 A4 A5" repeat="1000"/>
    <route id="B_main" edges="B0 B1" repeat="1000"/>
    <vehicle id="bg.19" type="basic" route="A_via1" depart="0.00" departEdge="7" departLane="1" departPos="137.19" departSpeed="max"/>
    <vehicle id="bg.18" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="0" departPos="102.00" departSpeed="max"/>
    <vehicle id="bg.17" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="2" departPos="66.63" departSpeed="max"/>
    <vehicle id="ego.2" type="behaviour" route="A_via1" depart="0.00" departEdge="7" departLane="1" departPos="35.77" departSpeed="max"/>
    <vehicle id="bg.16" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.15" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="2" departPos="201.50" departSpeed="max"/>
    <vehicle id="bg.14" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="1" departPos="156.20" departSpeed="max"/>
    <vehicle id="bg.13" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="137.34" departSpeed="max"/>
    <vehicle id="bg.12" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="2" departPos="110.08" departSpeed="max"/>
    <vehicle id="bg.11" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="1" departPos="66.22" departSpeed="max"/>
    <vehicle id="bg.10" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="36.58" departSpeed="max"/>
    <vehicle id="ego.1" type="behaviour" route="A_main" depart="0.00" departEdge="4" departLane="2" departPos="13.28" departSpeed="max"/>
    <vehicle id="bg.9" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="2" departPos="82.22" departSpeed="max"/>
    <vehicle id="bg.8" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="1" departPos="46.41" departSpeed="max"/>
    <vehicle id="bg.7" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="3" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.6" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="141.49" departSpeed="max"/>
    <vehicle id="bg.5" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="102.50" departSpeed="max"/>
    <vehicle id="bg.4" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="79.46" departSpeed="max"/>
    <vehicle id="bg.3" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="45.31" departSpeed="max"/>
    <vehicle id="ego.0" type="behaviour" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="11.92" departSpeed="max"/>
    <vehicle id="bg.0" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.1" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.2" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.38" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="496.17" departSpeed="max"/>
    <vehicle id="bg.37" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="455.71" departSpeed="max"/>
    <vehicle id="ego.5" type="behaviour" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="433.81" departSpeed="max"/>
    <vehicle id="bg.36" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="410.00" departSpeed="max"/>
    <vehicle id="bg.35" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="369.14" departSpeed="max"/>
    <vehicle id="bg.34" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="351.08" departSpeed="max"/>
    <vehicle id="bg.33" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="322.22" departSpeed="max"/>
    <vehicle id="bg.32" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="277.56" departSpeed="max"/>
    <vehicle id="bg.31" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="261.69" departSpeed="max"/>
    <vehicle id="bg.30" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="237.67" departSpeed="max"/>
    <vehicle id="ego.4" type="behaviour" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="196.49" departSpeed="max"/>
    <vehicle id="bg.29" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="168.76" departSpeed="max"/>
    <vehicle id="bg.28" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="147.03" departSpeed="max"/>
    <vehicle id="bg.27" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="114.88" departSpeed="max"/>
    <vehicle id="bg.26" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="92.84" departSpeed="max"/>
    <vehicle id="bg.25" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="53.04" departSpeed="max"/>
    <vehicle id="bg.24" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="31.02" departSpeed="max"/>
    <vehicle id="bg.23" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="ego.3" type="behaviour" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="100.62" departSpeed="max"/>
    <vehicle id="bg.22" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="2" departPos="61.04" departSpeed="max"/>
    <vehicle id="bg.21" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="1" departPos="38.99" departSpeed="max"/>
    <vehicle id="bg.20" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="20.92" departSpeed="max"/>
    <vehicle id="bg.39" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="1" departPos="10.00" departSpeed="max"/>
</routes>
