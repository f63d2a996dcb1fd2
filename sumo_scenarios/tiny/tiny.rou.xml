<?xml version="1.0" encoding="UTF-8"?>
<!-- tiny: 40 basic and 6 behaviour vehicles; every route is one lap repeated 1000 times.
     Written by `python -m sumo_scenarios.layout` from TINY in
     sumo_scenarios/layout.py: edit the parameters there, not this file. -->

<routes>
    <!-- basic: the background traffic (CARLA's "basic agents"). SUMO's Intelligent Driver Model (time
         gap tau=1 s, comfortable deceleration decel=2.5 m/s^2) and LC2013 lane changing. Slower than the
         egos and varied: desired speeds speedFactor ~ N(0.8, 0.1) of the limit (clipped to [0.5, 1.2]),
         so the egos catch up with them and follow; lcAssertive=1.5 accepts smaller gaps, so they also
         cut in ahead of the egos (from the next lane and from the on-ramps). IDM rather than SUMO's
         default Krauss: a Krauss driver brakes at its full decel whenever its safe speed drops, and an
         ego behind it then braked hard (over 3 m/s^2) about 13 times per 100 km for no reason it could
         see coming; the emergencies come from rlrn_data.events instead, each tagged with its cause. -->
    <vType id="basic" vClass="passenger" length="4.6" width="1.9" minGap="2.5" accel="2.6" decel="2.5"
           emergencyDecel="9.0" tau="1.0" speedFactor="normc(0.8,0.1,0.5,1.2)"
           carFollowModel="IDM" laneChangeModel="LC2013" lcAssertive="1.5" color="0.85,0.75,0.2"/>
    <!-- behaviour: the egos (CARLA's "behaviour agents"). Their speed is set every step by the
         rule-based expert of rlrn_data (speed mode 0), so SUMO's car-following model does not drive
         them; SUMO keeps lane keeping and lane changes (LC2013). lcSpeedGain=0.2: they seldom overtake,
         so they follow the slower traffic, as CARLA's BehaviorAgent does behind slow basic agents.
         accel/decel are what the expert's pedals reach (throttle 1: 2.6 m/s^2, brake 1: 8 m/s^2);
         decel=8 also tells the vehicles around how hard an ego may brake. -->
    <vType id="behaviour" vClass="passenger" length="4.6" width="1.9" minGap="2.5" accel="2.6" decel="8.0"
           emergencyDecel="9.0" tau="1.0" speedFactor="1.2" carFollowModel="Krauss" sigma="0"
           laneChangeModel="LC2013" lcSpeedGain="0.2" lcKeepRight="1.0" color="0.1,0.1,0.1"/>

    <route id="A_main" edges="A0 A1 A2 A3 A4 A5" repeat="1000"/>
    <route id="A_via1" edges="A0 A1 A_off1 A_local1 A_on1 A3 A4 A5" repeat="1000"/>
    <route id="B_main" edges="B0 B1" repeat="1000"/>
    <vehicle id="bg.18" type="basic" route="A_via1" depart="0.00" departEdge="7" departLane="0" departPos="98.99" departSpeed="max"/>
    <vehicle id="bg.17" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="2" departPos="69.36" departSpeed="max"/>
    <vehicle id="ego.2" type="behaviour" route="A_main" depart="0.00" departEdge="5" departLane="1" departPos="28.75" departSpeed="max"/>
    <vehicle id="bg.16" type="basic" route="A_via1" depart="0.00" departEdge="7" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.15" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="2" departPos="203.12" departSpeed="max"/>
    <vehicle id="bg.14" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="1" departPos="169.03" departSpeed="max"/>
    <vehicle id="bg.13" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="137.11" departSpeed="max"/>
    <vehicle id="bg.12" type="basic" route="A_via1" depart="0.00" departEdge="6" departLane="2" departPos="98.49" departSpeed="max"/>
    <vehicle id="bg.11" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="1" departPos="64.02" departSpeed="max"/>
    <vehicle id="bg.10" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="33.27" departSpeed="max"/>
    <vehicle id="ego.1" type="behaviour" route="A_main" depart="0.00" departEdge="4" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.9" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="2" departPos="76.88" departSpeed="max"/>
    <vehicle id="bg.8" type="basic" route="A_via1" depart="0.00" departEdge="5" departLane="1" departPos="35.78" departSpeed="max"/>
    <vehicle id="bg.7" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="3" departPos="12.73" departSpeed="max"/>
    <vehicle id="bg.6" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="150.18" departSpeed="max"/>
    <vehicle id="bg.5" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="116.43" departSpeed="max"/>
    <vehicle id="bg.4" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="81.78" departSpeed="max"/>
    <vehicle id="bg.3" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="41.93" departSpeed="max"/>
    <vehicle id="ego.0" type="behaviour" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="10.88" departSpeed="max"/>
    <vehicle id="bg.0" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.1" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.2" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.19" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.38" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="495.06" departSpeed="max"/>
    <vehicle id="bg.37" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="444.19" departSpeed="max"/>
    <vehicle id="ego.5" type="behaviour" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="437.13" departSpeed="max"/>
    <vehicle id="bg.36" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="410.41" departSpeed="max"/>
    <vehicle id="bg.35" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="361.45" departSpeed="max"/>
    <vehicle id="bg.34" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="345.20" departSpeed="max"/>
    <vehicle id="bg.33" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="326.28" departSpeed="max"/>
    <vehicle id="bg.32" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="280.59" departSpeed="max"/>
    <vehicle id="bg.31" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="259.87" departSpeed="max"/>
    <vehicle id="bg.30" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="241.49" departSpeed="max"/>
    <vehicle id="ego.4" type="behaviour" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="202.77" departSpeed="max"/>
    <vehicle id="bg.29" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="174.36" departSpeed="max"/>
    <vehicle id="bg.28" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="153.92" departSpeed="max"/>
    <vehicle id="bg.27" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="110.17" departSpeed="max"/>
    <vehicle id="bg.26" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="87.57" departSpeed="max"/>
    <vehicle id="bg.25" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="0" departPos="64.82" departSpeed="max"/>
    <vehicle id="bg.24" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="34.69" departSpeed="max"/>
    <vehicle id="bg.23" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="ego.3" type="behaviour" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="97.44" departSpeed="max"/>
    <vehicle id="bg.22" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="2" departPos="55.47" departSpeed="max"/>
    <vehicle id="bg.21" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="1" departPos="38.82" departSpeed="max"/>
    <vehicle id="bg.20" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="16.37" departSpeed="max"/>
    <vehicle id="bg.39" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="1" departPos="10.00" departSpeed="max"/>
</routes>
