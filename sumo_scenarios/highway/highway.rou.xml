<?xml version="1.0" encoding="UTF-8"?>
<!-- highway: 300 basic and 20 behaviour vehicles; every route is one lap repeated 1000 times.
     Written by `python -m sumo_scenarios.layout` from HIGHWAY in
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

    <route id="A_main" edges="A0 A1 A2 A3 A4 A5 A6 A7 A8 A9" repeat="1000"/>
    <route id="A_via1" edges="A0 A1 A_off1 A_local1 A_on1 A3 A4 A5 A6 A7 A8 A9" repeat="1000"/>
    <route id="A_via2" edges="A0 A1 A2 A3 A4 A5 A_off2 A_local2 A_on2 A7 A8 A9" repeat="1000"/>
    <route id="A_via12" edges="A0 A1 A_off1 A_local1 A_on1 A3 A4 A5 A_off2 A_local2 A_on2 A7 A8 A9" repeat="1000"/>
    <route id="B_main" edges="B0 B1 B2 B3 B4 B5 B6 B7 B8 B9" repeat="1000"/>
    <route id="B_via1" edges="B0 B1 B2 B_off1 B_local1 B_on1 B4 B5 B6 B7 B8 B9" repeat="1000"/>
    <route id="B_via2" edges="B0 B1 B2 B3 B4 B5 B6 B_off2 B_local2 B_on2 B8 B9" repeat="1000"/>
    <route id="B_via12" edges="B0 B1 B2 B_off1 B_local1 B_on1 B4 B5 B6 B_off2 B_local2 B_on2 B8 B9" repeat="1000"/>
    <vehicle id="bg.148" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="2" departPos="411.44" departSpeed="max"/>
    <vehicle id="bg.147" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="1" departPos="386.70" departSpeed="max"/>
    <vehicle id="bg.146" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="0" departPos="358.30" departSpeed="max"/>
    <vehicle id="bg.145" type="basic" route="A_via12" depart="0.00" departEdge="13" departLane="2" departPos="352.94" departSpeed="max"/>
    <vehicle id="bg.144" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="1" departPos="328.17" departSpeed="max"/>
    <vehicle id="bg.143" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="0" departPos="299.70" departSpeed="max"/>
    <vehicle id="ego.9" type="behaviour" route="A_main" depart="0.00" departEdge="9" departLane="2" departPos="294.56" departSpeed="max"/>
    <vehicle id="bg.142" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="1" departPos="266.79" departSpeed="max"/>
    <vehicle id="bg.141" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="0" departPos="238.23" departSpeed="max"/>
    <vehicle id="bg.140" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="2" departPos="234.69" departSpeed="max"/>
    <vehicle id="bg.139" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="1" departPos="209.39" departSpeed="max"/>
    <vehicle id="bg.138" type="basic" route="A_via2" depart="0.00" departEdge="11" departLane="0" departPos="184.99" departSpeed="max"/>
    <vehicle id="bg.137" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="2" departPos="166.27" departSpeed="max"/>
    <vehicle id="bg.136" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="1" departPos="141.54" departSpeed="max"/>
    <vehicle id="bg.135" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="0" departPos="122.81" departSpeed="max"/>
    <vehicle id="bg.134" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="2" departPos="110.57" departSpeed="max"/>
    <vehicle id="bg.133" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="1" departPos="88.68" departSpeed="max"/>
    <vehicle id="bg.132" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="0" departPos="65.88" departSpeed="max"/>
    <vehicle id="bg.131" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="2" departPos="51.02" departSpeed="max"/>
    <vehicle id="bg.130" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="1" departPos="25.00" departSpeed="max"/>
    <vehicle id="bg.129" type="basic" route="A_main" depart="0.00" departEdge="9" departLane="0" departPos="10.68" departSpeed="max"/>
    <vehicle id="bg.128" type="basic" route="A_via1" depart="0.00" departEdge="11" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="ego.8" type="behaviour" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="882.95" departSpeed="max"/>
    <vehicle id="bg.127" type="basic" route="A_via12" depart="0.00" departEdge="12" departLane="0" departPos="854.18" departSpeed="max"/>
    <vehicle id="bg.126" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="838.59" departSpeed="max"/>
    <vehicle id="bg.125" type="basic" route="A_via2" depart="0.00" departEdge="10" departLane="1" departPos="825.16" departSpeed="max"/>
    <vehicle id="bg.124" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="798.74" departSpeed="max"/>
    <vehicle id="bg.123" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="781.90" departSpeed="max"/>
    <vehicle id="bg.122" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="761.93" departSpeed="max"/>
    <vehicle id="bg.121" type="basic" route="A_via1" depart="0.00" departEdge="10" departLane="0" departPos="741.81" departSpeed="max"/>
    <vehicle id="bg.120" type="basic" route="A_via12" depart="0.00" departEdge="12" departLane="2" departPos="722.88" departSpeed="max"/>
    <vehicle id="bg.119" type="basic" route="A_via2" depart="0.00" departEdge="10" departLane="1" departPos="707.14" departSpeed="max"/>
    <vehicle id="bg.118" type="basic" route="A_via1" depart="0.00" departEdge="10" departLane="0" departPos="690.15" departSpeed="max"/>
    <vehicle id="bg.117" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="673.75" departSpeed="max"/>
    <vehicle id="bg.116" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="647.51" departSpeed="max"/>
    <vehicle id="bg.115" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="629.10" departSpeed="max"/>
    <vehicle id="bg.114" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="608.28" departSpeed="max"/>
    <vehicle id="bg.113" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="591.82" departSpeed="max"/>
    <vehicle id="ego.7" type="behaviour" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="570.24" departSpeed="max"/>
    <vehicle id="bg.112" type="basic" route="A_via12" depart="0.00" departEdge="12" departLane="2" departPos="555.16" departSpeed="max"/>
    <vehicle id="bg.111" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="540.08" departSpeed="max"/>
    <vehicle id="bg.110" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="514.68" departSpeed="max"/>
    <vehicle id="bg.109" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="500.66" departSpeed="max"/>
    <vehicle id="bg.108" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="478.47" departSpeed="max"/>
    <vehicle id="bg.107" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="454.80" departSpeed="max"/>
    <vehicle id="bg.106" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="445.47" departSpeed="max"/>
    <vehicle id="bg.105" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="418.55" departSpeed="max"/>
    <vehicle id="bg.104" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="401.15" departSpeed="max"/>
    <vehicle id="bg.103" type="basic" route="A_via2" depart="0.00" departEdge="10" departLane="2" departPos="379.00" departSpeed="max"/>
    <vehicle id="bg.102" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="360.37" departSpeed="max"/>
    <vehicle id="bg.101" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="345.78" departSpeed="max"/>
    <vehicle id="bg.100" type="basic" route="A_via1" depart="0.00" departEdge="10" departLane="2" departPos="322.89" departSpeed="max"/>
    <vehicle id="bg.99" type="basic" route="A_via12" depart="0.00" departEdge="12" departLane="1" departPos="302.23" departSpeed="max"/>
    <vehicle id="bg.98" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="282.74" departSpeed="max"/>
    <vehicle id="ego.6" type="behaviour" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="265.93" departSpeed="max"/>
    <vehicle id="bg.97" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="248.50" departSpeed="max"/>
    <vehicle id="bg.96" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="234.38" departSpeed="max"/>
    <vehicle id="bg.95" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="207.55" departSpeed="max"/>
    <vehicle id="bg.94" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="189.99" departSpeed="max"/>
    <vehicle id="bg.93" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="171.33" departSpeed="max"/>
    <vehicle id="bg.92" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="156.78" departSpeed="max"/>
    <vehicle id="bg.91" type="basic" route="A_via2" depart="0.00" departEdge="10" departLane="1" departPos="131.60" departSpeed="max"/>
    <vehicle id="bg.90" type="basic" route="A_via1" depart="0.00" departEdge="10" departLane="0" departPos="111.15" departSpeed="max"/>
    <vehicle id="bg.89" type="basic" route="A_via12" depart="0.00" departEdge="12" departLane="2" departPos="92.05" departSpeed="max"/>
    <vehicle id="bg.88" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="75.90" departSpeed="max"/>
    <vehicle id="bg.87" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="62.74" departSpeed="max"/>
    <vehicle id="bg.86" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="2" departPos="38.28" departSpeed="max"/>
    <vehicle id="bg.85" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="1" departPos="16.80" departSpeed="max"/>
    <vehicle id="bg.84" type="basic" route="A_main" depart="0.00" departEdge="8" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.83" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="3" departPos="187.74" departSpeed="max"/>
    <vehicle id="ego.5" type="behaviour" route="A_main" depart="0.00" departEdge="7" departLane="2" departPos="166.96" departSpeed="max"/>
    <vehicle id="bg.82" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="1" departPos="150.71" departSpeed="max"/>
    <vehicle id="bg.81" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="3" departPos="132.25" departSpeed="max"/>
    <vehicle id="bg.80" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="2" departPos="114.26" departSpeed="max"/>
    <vehicle id="bg.79" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="1" departPos="88.30" departSpeed="max"/>
    <vehicle id="bg.78" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="3" departPos="74.03" departSpeed="max"/>
    <vehicle id="bg.77" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="2" departPos="55.38" departSpeed="max"/>
    <vehicle id="bg.76" type="basic" route="A_main" depart="0.00" departEdge="7" departLane="1" departPos="28.69" departSpeed="max"/>
    <vehicle id="bg.74" type="basic" route="A_via1" depart="0.00" departEdge="9" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.75" type="basic" route="A_via2" depart="0.00" departEdge="9" departLane="3" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.73" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="0" departPos="379.88" departSpeed="max"/>
    <vehicle id="bg.72" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="2" departPos="371.10" departSpeed="max"/>
    <vehicle id="bg.71" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="1" departPos="346.87" departSpeed="max"/>
    <vehicle id="bg.70" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="0" departPos="321.75" departSpeed="max"/>
    <vehicle id="bg.69" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="2" departPos="303.02" departSpeed="max"/>
    <vehicle id="bg.68" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="1" departPos="284.18" departSpeed="max"/>
    <vehicle id="ego.4" type="behaviour" route="A_main" depart="0.00" departEdge="6" departLane="0" departPos="258.98" departSpeed="max"/>
    <vehicle id="bg.67" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="2" departPos="246.76" departSpeed="max"/>
    <vehicle id="bg.66" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="1" departPos="223.59" departSpeed="max"/>
    <vehicle id="bg.65" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="0" departPos="205.43" departSpeed="max"/>
    <vehicle id="bg.64" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="2" departPos="191.94" departSpeed="max"/>
    <vehicle id="bg.63" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="1" departPos="165.07" departSpeed="max"/>
    <vehicle id="bg.62" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="0" departPos="142.33" departSpeed="max"/>
    <vehicle id="bg.61" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="2" departPos="126.29" departSpeed="max"/>
    <vehicle id="bg.60" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="1" departPos="113.22" departSpeed="max"/>
    <vehicle id="bg.59" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="0" departPos="89.34" departSpeed="max"/>
    <vehicle id="bg.58" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="2" departPos="69.36" departSpeed="max"/>
    <vehicle id="bg.57" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="1" departPos="53.25" departSpeed="max"/>
    <vehicle id="bg.56" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="0" departPos="29.62" departSpeed="max"/>
    <vehicle id="bg.54" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.55" type="basic" route="A_main" depart="0.00" departEdge="6" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.53" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="1" departPos="92.94" departSpeed="max"/>
    <vehicle id="ego.3" type="behaviour" route="A_main" depart="0.00" departEdge="5" departLane="3" departPos="77.22" departSpeed="max"/>
    <vehicle id="bg.52" type="basic" route="A_via12" depart="0.00" departEdge="7" departLane="2" departPos="54.52" departSpeed="max"/>
    <vehicle id="bg.51" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="1" departPos="42.24" departSpeed="max"/>
    <vehicle id="bg.50" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="3" departPos="16.76" departSpeed="max"/>
    <vehicle id="bg.49" type="basic" route="A_main" depart="0.00" departEdge="5" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.48" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="222.24" departSpeed="max"/>
    <vehicle id="bg.47" type="basic" route="A_via2" depart="0.00" departEdge="4" departLane="2" departPos="204.69" departSpeed="max"/>
    <vehicle id="bg.46" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="1" departPos="186.56" departSpeed="max"/>
    <vehicle id="bg.45" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="159.85" departSpeed="max"/>
    <vehicle id="bg.44" type="basic" route="A_via1" depart="0.00" departEdge="6" departLane="2" departPos="143.49" departSpeed="max"/>
    <vehicle id="bg.43" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="1" departPos="130.08" departSpeed="max"/>
    <vehicle id="bg.42" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="104.65" departSpeed="max"/>
    <vehicle id="bg.41" type="basic" route="A_via12" depart="0.00" departEdge="6" departLane="2" departPos="85.76" departSpeed="max"/>
    <vehicle id="bg.40" type="basic" route="A_via2" depart="0.00" departEdge="4" departLane="1" departPos="68.09" departSpeed="max"/>
    <vehicle id="bg.39" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="49.78" departSpeed="max"/>
    <vehicle id="bg.38" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="2" departPos="29.36" departSpeed="max"/>
    <vehicle id="ego.2" type="behaviour" route="A_main" depart="0.00" departEdge="4" departLane="1" departPos="10.56" departSpeed="max"/>
    <vehicle id="bg.37" type="basic" route="A_main" depart="0.00" departEdge="4" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.36" type="basic" route="A_via1" depart="0.00" departEdge="5" departLane="3" departPos="175.85" departSpeed="max"/>
    <vehicle id="bg.35" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="2" departPos="153.89" departSpeed="max"/>
    <vehicle id="bg.34" type="basic" route="A_via12" depart="0.00" departEdge="5" departLane="1" departPos="138.07" departSpeed="max"/>
    <vehicle id="bg.33" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="3" departPos="113.26" departSpeed="max"/>
    <vehicle id="bg.32" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="2" departPos="96.59" departSpeed="max"/>
    <vehicle id="bg.31" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="1" departPos="80.60" departSpeed="max"/>
    <vehicle id="bg.30" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="3" departPos="62.24" departSpeed="max"/>
    <vehicle id="bg.29" type="basic" route="A_via2" depart="0.00" departEdge="3" departLane="2" departPos="35.18" departSpeed="max"/>
    <vehicle id="bg.28" type="basic" route="A_main" depart="0.00" departEdge="3" departLane="1" departPos="19.82" departSpeed="max"/>
    <vehicle id="bg.27" type="basic" route="A_via1" depart="0.00" departEdge="5" departLane="3" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.26" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="382.09" departSpeed="max"/>
    <vehicle id="bg.25" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="364.64" departSpeed="max"/>
    <vehicle id="bg.24" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="345.00" departSpeed="max"/>
    <vehicle id="bg.23" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="321.04" departSpeed="max"/>
    <vehicle id="ego.1" type="behaviour" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="309.57" departSpeed="max"/>
    <vehicle id="bg.22" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="290.31" departSpeed="max"/>
    <vehicle id="bg.21" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="270.12" departSpeed="max"/>
    <vehicle id="bg.20" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="250.11" departSpeed="max"/>
    <vehicle id="bg.19" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="228.07" departSpeed="max"/>
    <vehicle id="bg.18" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="207.95" departSpeed="max"/>
    <vehicle id="bg.17" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="194.70" departSpeed="max"/>
    <vehicle id="bg.16" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="175.74" departSpeed="max"/>
    <vehicle id="bg.15" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="156.93" departSpeed="max"/>
    <vehicle id="bg.14" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="138.85" departSpeed="max"/>
    <vehicle id="bg.13" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="113.05" departSpeed="max"/>
    <vehicle id="bg.12" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="93.01" departSpeed="max"/>
    <vehicle id="bg.11" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="74.62" departSpeed="max"/>
    <vehicle id="bg.10" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="56.59" departSpeed="max"/>
    <vehicle id="bg.9" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="40.04" departSpeed="max"/>
    <vehicle id="bg.8" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="0" departPos="18.03" departSpeed="max"/>
    <vehicle id="bg.7" type="basic" route="A_main" depart="0.00" departEdge="2" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="ego.0" type="behaviour" route="A_main" depart="0.00" departEdge="2" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.6" type="basic" route="A_main" depart="0.00" departEdge="1" departLane="1" departPos="87.60" departSpeed="max"/>
    <vehicle id="bg.5" type="basic" route="A_via12" depart="0.00" departEdge="1" departLane="3" departPos="63.67" departSpeed="max"/>
    <vehicle id="bg.4" type="basic" route="A_main" depart="0.00" departEdge="1" departLane="2" departPos="41.46" departSpeed="max"/>
    <vehicle id="bg.3" type="basic" route="A_main" depart="0.00" departEdge="1" departLane="1" departPos="23.28" departSpeed="max"/>
    <vehicle id="bg.0" type="basic" route="A_via1" depart="0.00" departEdge="1" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.1" type="basic" route="A_via2" depart="0.00" departEdge="1" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.2" type="basic" route="A_main" depart="0.00" departEdge="1" departLane="3" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.149" type="basic" route="A_main" depart="0.00" departEdge="1" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.298" type="basic" route="B_main" depart="0.00" departEdge="9" departLane="2" departPos="24.23" departSpeed="max"/>
    <vehicle id="bg.296" type="basic" route="B_main" depart="0.00" departEdge="9" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.297" type="basic" route="B_main" depart="0.00" departEdge="9" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.295" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="3" departPos="169.82" departSpeed="max"/>
    <vehicle id="bg.294" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="2" departPos="152.28" departSpeed="max"/>
    <vehicle id="bg.293" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="1" departPos="132.17" departSpeed="max"/>
    <vehicle id="ego.19" type="behaviour" route="B_main" depart="0.00" departEdge="8" departLane="3" departPos="108.89" departSpeed="max"/>
    <vehicle id="bg.292" type="basic" route="B_via2" depart="0.00" departEdge="10" departLane="2" departPos="92.56" departSpeed="max"/>
    <vehicle id="bg.291" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="1" departPos="76.72" departSpeed="max"/>
    <vehicle id="bg.290" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="3" departPos="52.88" departSpeed="max"/>
    <vehicle id="bg.289" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="2" departPos="34.37" departSpeed="max"/>
    <vehicle id="bg.288" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="1" departPos="10.76" departSpeed="max"/>
    <vehicle id="bg.287" type="basic" route="B_main" depart="0.00" departEdge="8" departLane="3" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.286" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="1" departPos="376.30" departSpeed="max"/>
    <vehicle id="bg.285" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="0" departPos="361.29" departSpeed="max"/>
    <vehicle id="bg.284" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="2" departPos="339.75" departSpeed="max"/>
    <vehicle id="bg.283" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="1" departPos="319.76" departSpeed="max"/>
    <vehicle id="bg.282" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="0" departPos="304.91" departSpeed="max"/>
    <vehicle id="bg.281" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="2" departPos="279.75" departSpeed="max"/>
    <vehicle id="bg.280" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="1" departPos="263.93" departSpeed="max"/>
    <vehicle id="bg.279" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="0" departPos="243.49" departSpeed="max"/>
    <vehicle id="bg.278" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="2" departPos="223.28" departSpeed="max"/>
    <vehicle id="ego.18" type="behaviour" route="B_main" depart="0.00" departEdge="7" departLane="1" departPos="210.50" departSpeed="max"/>
    <vehicle id="bg.277" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="0" departPos="187.08" departSpeed="max"/>
    <vehicle id="bg.276" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="2" departPos="170.88" departSpeed="max"/>
    <vehicle id="bg.275" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="1" departPos="148.53" departSpeed="max"/>
    <vehicle id="bg.274" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="0" departPos="130.25" departSpeed="max"/>
    <vehicle id="bg.273" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="2" departPos="111.30" departSpeed="max"/>
    <vehicle id="bg.272" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="1" departPos="94.26" departSpeed="max"/>
    <vehicle id="bg.271" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="0" departPos="71.65" departSpeed="max"/>
    <vehicle id="bg.270" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="2" departPos="51.24" departSpeed="max"/>
    <vehicle id="bg.269" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="1" departPos="34.78" departSpeed="max"/>
    <vehicle id="bg.268" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="0" departPos="13.36" departSpeed="max"/>
    <vehicle id="bg.267" type="basic" route="B_main" depart="0.00" departEdge="7" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.266" type="basic" route="B_main" depart="0.00" departEdge="6" departLane="2" departPos="99.60" departSpeed="max"/>
    <vehicle id="bg.265" type="basic" route="B_main" depart="0.00" departEdge="6" departLane="1" departPos="82.15" departSpeed="max"/>
    <vehicle id="bg.264" type="basic" route="B_main" depart="0.00" departEdge="6" departLane="3" departPos="61.30" departSpeed="max"/>
    <vehicle id="bg.263" type="basic" route="B_main" depart="0.00" departEdge="6" departLane="2" departPos="43.49" departSpeed="max"/>
    <vehicle id="ego.17" type="behaviour" route="B_main" depart="0.00" departEdge="6" departLane="1" departPos="19.10" departSpeed="max"/>
    <vehicle id="bg.262" type="basic" route="B_main" depart="0.00" departEdge="6" departLane="3" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.261" type="basic" route="B_via1" depart="0.00" departEdge="7" departLane="1" departPos="1038.38" departSpeed="max"/>
    <vehicle id="bg.260" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="1028.84" departSpeed="max"/>
    <vehicle id="bg.259" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="994.20" departSpeed="max"/>
    <vehicle id="bg.258" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="986.82" departSpeed="max"/>
    <vehicle id="bg.257" type="basic" route="B_via12" depart="0.00" departEdge="7" departLane="0" departPos="971.59" departSpeed="max"/>
    <vehicle id="bg.256" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="939.20" departSpeed="max"/>
    <vehicle id="bg.255" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="928.65" departSpeed="max"/>
    <vehicle id="bg.254" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="923.78" departSpeed="max"/>
    <vehicle id="bg.253" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="876.71" departSpeed="max"/>
    <vehicle id="bg.252" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="867.72" departSpeed="max"/>
    <vehicle id="bg.251" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="865.78" departSpeed="max"/>
    <vehicle id="bg.250" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="823.27" departSpeed="max"/>
    <vehicle id="bg.249" type="basic" route="B_via2" depart="0.00" departEdge="5" departLane="1" departPos="811.92" departSpeed="max"/>
    <vehicle id="bg.248" type="basic" route="B_via1" depart="0.00" departEdge="7" departLane="0" departPos="808.88" departSpeed="max"/>
    <vehicle id="ego.16" type="behaviour" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="769.73" departSpeed="max"/>
    <vehicle id="bg.247" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="761.00" departSpeed="max"/>
    <vehicle id="bg.246" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="753.73" departSpeed="max"/>
    <vehicle id="bg.245" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="711.47" departSpeed="max"/>
    <vehicle id="bg.244" type="basic" route="B_via12" depart="0.00" departEdge="7" departLane="1" departPos="703.14" departSpeed="max"/>
    <vehicle id="bg.243" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="692.17" departSpeed="max"/>
    <vehicle id="bg.242" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="663.11" departSpeed="max"/>
    <vehicle id="bg.241" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="649.97" departSpeed="max"/>
    <vehicle id="bg.240" type="basic" route="B_via2" depart="0.00" departEdge="5" departLane="0" departPos="633.44" departSpeed="max"/>
    <vehicle id="bg.239" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="607.86" departSpeed="max"/>
    <vehicle id="bg.238" type="basic" route="B_via1" depart="0.00" departEdge="7" departLane="1" departPos="594.54" departSpeed="max"/>
    <vehicle id="bg.237" type="basic" route="B_via12" depart="0.00" departEdge="7" departLane="0" departPos="583.81" departSpeed="max"/>
    <vehicle id="bg.236" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="546.51" departSpeed="max"/>
    <vehicle id="bg.235" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="541.28" departSpeed="max"/>
    <vehicle id="bg.234" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="522.68" departSpeed="max"/>
    <vehicle id="bg.233" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="495.35" departSpeed="max"/>
    <vehicle id="ego.15" type="behaviour" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="483.12" departSpeed="max"/>
    <vehicle id="bg.232" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="469.33" departSpeed="max"/>
    <vehicle id="bg.231" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="438.56" departSpeed="max"/>
    <vehicle id="bg.230" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="424.30" departSpeed="max"/>
    <vehicle id="bg.229" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="416.54" departSpeed="max"/>
    <vehicle id="bg.228" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="385.00" departSpeed="max"/>
    <vehicle id="bg.227" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="367.77" departSpeed="max"/>
    <vehicle id="bg.226" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="354.60" departSpeed="max"/>
    <vehicle id="bg.225" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="330.13" departSpeed="max"/>
    <vehicle id="bg.224" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="313.82" departSpeed="max"/>
    <vehicle id="bg.223" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="299.32" departSpeed="max"/>
    <vehicle id="bg.222" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="278.00" departSpeed="max"/>
    <vehicle id="bg.221" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="259.30" departSpeed="max"/>
    <vehicle id="bg.220" type="basic" route="B_via2" depart="0.00" departEdge="5" departLane="0" departPos="245.55" departSpeed="max"/>
    <vehicle id="bg.219" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="222.69" departSpeed="max"/>
    <vehicle id="bg.218" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="203.37" departSpeed="max"/>
    <vehicle id="ego.14" type="behaviour" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="190.37" departSpeed="max"/>
    <vehicle id="bg.217" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="159.78" departSpeed="max"/>
    <vehicle id="bg.216" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="142.62" departSpeed="max"/>
    <vehicle id="bg.215" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="133.60" departSpeed="max"/>
    <vehicle id="bg.214" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="105.89" departSpeed="max"/>
    <vehicle id="bg.213" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="1" departPos="89.03" departSpeed="max"/>
    <vehicle id="bg.212" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="71.88" departSpeed="max"/>
    <vehicle id="bg.211" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="2" departPos="52.95" departSpeed="max"/>
    <vehicle id="bg.210" type="basic" route="B_via1" depart="0.00" departEdge="7" departLane="1" departPos="36.03" departSpeed="max"/>
    <vehicle id="bg.209" type="basic" route="B_main" depart="0.00" departEdge="5" departLane="0" departPos="17.71" departSpeed="max"/>
    <vehicle id="bg.208" type="basic" route="B_via12" depart="0.00" departEdge="7" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.207" type="basic" route="B_main" depart="0.00" departEdge="4" departLane="2" departPos="183.07" departSpeed="max"/>
    <vehicle id="bg.206" type="basic" route="B_via2" depart="0.00" departEdge="4" departLane="1" departPos="157.33" departSpeed="max"/>
    <vehicle id="bg.205" type="basic" route="B_main" depart="0.00" departEdge="4" departLane="3" departPos="138.71" departSpeed="max"/>
    <vehicle id="bg.204" type="basic" route="B_via1" depart="0.00" departEdge="6" departLane="2" departPos="124.47" departSpeed="max"/>
    <vehicle id="bg.203" type="basic" route="B_via12" depart="0.00" departEdge="6" departLane="1" departPos="100.68" departSpeed="max"/>
    <vehicle id="ego.13" type="behaviour" route="B_main" depart="0.00" departEdge="4" departLane="3" departPos="80.25" departSpeed="max"/>
    <vehicle id="bg.202" type="basic" route="B_main" depart="0.00" departEdge="4" departLane="2" departPos="70.31" departSpeed="max"/>
    <vehicle id="bg.201" type="basic" route="B_via2" depart="0.00" departEdge="4" departLane="1" departPos="44.33" departSpeed="max"/>
    <vehicle id="bg.200" type="basic" route="B_via1" depart="0.00" departEdge="6" departLane="3" departPos="31.07" departSpeed="max"/>
    <vehicle id="bg.198" type="basic" route="B_main" depart="0.00" departEdge="4" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.199" type="basic" route="B_main" depart="0.00" departEdge="4" departLane="2" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.197" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="2" departPos="366.16" departSpeed="max"/>
    <vehicle id="bg.196" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="1" departPos="349.51" departSpeed="max"/>
    <vehicle id="bg.195" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="0" departPos="332.62" departSpeed="max"/>
    <vehicle id="bg.194" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="2" departPos="308.84" departSpeed="max"/>
    <vehicle id="bg.193" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="1" departPos="293.58" departSpeed="max"/>
    <vehicle id="bg.192" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="0" departPos="279.15" departSpeed="max"/>
    <vehicle id="bg.191" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="2" departPos="256.87" departSpeed="max"/>
    <vehicle id="bg.190" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="1" departPos="241.02" departSpeed="max"/>
    <vehicle id="bg.189" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="0" departPos="219.29" departSpeed="max"/>
    <vehicle id="bg.188" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="2" departPos="198.16" departSpeed="max"/>
    <vehicle id="ego.12" type="behaviour" route="B_main" depart="0.00" departEdge="3" departLane="1" departPos="181.90" departSpeed="max"/>
    <vehicle id="bg.187" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="0" departPos="160.27" departSpeed="max"/>
    <vehicle id="bg.186" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="2" departPos="146.54" departSpeed="max"/>
    <vehicle id="bg.185" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="1" departPos="121.68" departSpeed="max"/>
    <vehicle id="bg.184" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="0" departPos="106.91" departSpeed="max"/>
    <vehicle id="bg.183" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="2" departPos="88.85" departSpeed="max"/>
    <vehicle id="bg.182" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="1" departPos="62.00" departSpeed="max"/>
    <vehicle id="bg.181" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="0" departPos="46.13" departSpeed="max"/>
    <vehicle id="bg.180" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="2" departPos="31.39" departSpeed="max"/>
    <vehicle id="bg.179" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="1" departPos="11.52" departSpeed="max"/>
    <vehicle id="bg.178" type="basic" route="B_main" depart="0.00" departEdge="3" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.177" type="basic" route="B_main" depart="0.00" departEdge="2" departLane="3" departPos="96.01" departSpeed="max"/>
    <vehicle id="bg.176" type="basic" route="B_via12" depart="0.00" departEdge="2" departLane="2" departPos="69.46" departSpeed="max"/>
    <vehicle id="bg.175" type="basic" route="B_main" depart="0.00" departEdge="2" departLane="1" departPos="52.69" departSpeed="max"/>
    <vehicle id="bg.174" type="basic" route="B_main" depart="0.00" departEdge="2" departLane="3" departPos="38.54" departSpeed="max"/>
    <vehicle id="bg.173" type="basic" route="B_main" depart="0.00" departEdge="2" departLane="2" departPos="10.97" departSpeed="max"/>
    <vehicle id="ego.11" type="behaviour" route="B_main" depart="0.00" departEdge="2" departLane="1" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.172" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="2" departPos="30.35" departSpeed="max"/>
    <vehicle id="bg.171" type="basic" route="B_main" depart="0.00" departEdge="1" departLane="1" departPos="17.12" departSpeed="max"/>
    <vehicle id="bg.170" type="basic" route="B_via2" depart="0.00" departEdge="1" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.169" type="basic" route="B_via1" depart="0.00" departEdge="0" departLane="2" departPos="358.23" departSpeed="max"/>
    <vehicle id="bg.168" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="1" departPos="348.79" departSpeed="max"/>
    <vehicle id="bg.167" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="345.59" departSpeed="max"/>
    <vehicle id="bg.166" type="basic" route="B_via12" depart="0.00" departEdge="0" departLane="2" departPos="306.83" departSpeed="max"/>
    <vehicle id="bg.165" type="basic" route="B_via2" depart="0.00" departEdge="0" departLane="1" departPos="299.19" departSpeed="max"/>
    <vehicle id="bg.164" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="283.83" departSpeed="max"/>
    <vehicle id="bg.163" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="2" departPos="257.73" departSpeed="max"/>
    <vehicle id="bg.162" type="basic" route="B_via1" depart="0.00" departEdge="0" departLane="1" departPos="240.53" departSpeed="max"/>
    <vehicle id="bg.161" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="231.23" departSpeed="max"/>
    <vehicle id="bg.160" type="basic" route="B_via12" depart="0.00" departEdge="0" departLane="2" departPos="206.70" departSpeed="max"/>
    <vehicle id="bg.159" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="1" departPos="192.62" departSpeed="max"/>
    <vehicle id="bg.158" type="basic" route="B_via2" depart="0.00" departEdge="0" departLane="0" departPos="176.74" departSpeed="max"/>
    <vehicle id="ego.10" type="behaviour" route="B_main" depart="0.00" departEdge="0" departLane="2" departPos="152.88" departSpeed="max"/>
    <vehicle id="bg.157" type="basic" route="B_via1" depart="0.00" departEdge="0" departLane="1" departPos="136.72" departSpeed="max"/>
    <vehicle id="bg.156" type="basic" route="B_via12" depart="0.00" departEdge="0" departLane="0" departPos="117.40" departSpeed="max"/>
    <vehicle id="bg.155" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="2" departPos="101.09" departSpeed="max"/>
    <vehicle id="bg.154" type="basic" route="B_via2" depart="0.00" departEdge="0" departLane="1" departPos="77.41" departSpeed="max"/>
    <vehicle id="bg.153" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="62.33" departSpeed="max"/>
    <vehicle id="bg.152" type="basic" route="B_via1" depart="0.00" departEdge="0" departLane="2" departPos="43.09" departSpeed="max"/>
    <vehicle id="bg.151" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="1" departPos="29.59" departSpeed="max"/>
    <vehicle id="bg.150" type="basic" route="B_main" depart="0.00" departEdge="0" departLane="0" departPos="10.00" departSpeed="max"/>
    <vehicle id="bg.299" type="basic" route="B_via12" depart="0.00" departEdge="0" departLane="0" departPos="10.00" departSpeed="max"/>
</routes>
