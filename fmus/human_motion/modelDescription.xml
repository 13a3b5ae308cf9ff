<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="human_motion"
  guid="{5b0d8f7e-3c1a-4e2b-9d64-7a1f0c2e9b32}"
  description="Hand of a human operator in a collaborative disassembly cell: minimum-jerk reaches, seeded work durations, stand-by moves after 000 Sec. III-A, safety ranges after 001 Eq. (1)"
  version="1.1.0"
  generationTool="hrc-twin fmus/build.py"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="human_motion"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="model.c"/>
      <File name="fmi2_cs.c"/>
    </SourceFiles>
  </CoSimulation>

  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logEvents" description="state changes and finished tasks"/>
    <Category name="logStatusWarning" description="warnings"/>
    <Category name="logStatusError" description="errors (always reported)"/>
  </LogCategories>

  <DefaultExperiment startTime="0.0" stopTime="30.0" stepSize="0.01"/>

  <ModelVariables>
    <!-- inputs -->
    <!-- 1 --><ScalarVariable name="target_x" valueReference="1" causality="input" variability="discrete" description="task position x"><Real unit="m" min="-10" max="10" start="0.75"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="target_y" valueReference="2" causality="input" variability="discrete" description="task position y"><Real unit="m" min="-10" max="10" start="0.0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="target_z" valueReference="3" causality="input" variability="discrete" description="task position z"><Real unit="m" min="-10" max="10" start="0.1"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="command" valueReference="100" causality="input" variability="discrete" description="0 stand by (no new order), 1 go to the target and work on it, 2 move to stand-by, 3 step aside to the target and rest there"><Integer min="0" max="3" start="0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="work_time" valueReference="4" causality="input" variability="discrete" description="nominal (mean) work time of the task"><Real unit="s" min="0" max="86400" start="6.0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="condition" valueReference="101" causality="input" variability="discrete" description="screw condition of the task: 0 normal, 1 rusted"><Integer min="0" max="1" start="0"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="robot_x" valueReference="5" causality="input" variability="continuous" description="robot tool position x"><Real unit="m" min="-10" max="10" start="0.3"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="robot_y" valueReference="6" causality="input" variability="continuous" description="robot tool position y"><Real unit="m" min="-10" max="10" start="-0.25"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="robot_z" valueReference="7" causality="input" variability="continuous" description="robot tool position z"><Real unit="m" min="-10" max="10" start="0.3"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="hint_x" valueReference="8" causality="input" variability="discrete" description="x of the unit vector toward the mean direction of the unfinished tasks (000 Sec. III-A Case II); 0 when none"><Real min="-1" max="1" start="0.0"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="hint_y" valueReference="9" causality="input" variability="discrete" description="y of that unit vector; 0 when none"><Real min="-1" max="1" start="0.0"/></ScalarVariable>
    <!-- outputs -->
    <!-- 12 --><ScalarVariable name="hand_x" valueReference="20" causality="output" variability="continuous" initial="calculated" description="hand position x"><Real unit="m"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="hand_y" valueReference="21" causality="output" variability="continuous" initial="calculated" description="hand position y"><Real unit="m"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="hand_z" valueReference="22" causality="output" variability="continuous" initial="calculated" description="hand position z (never below the table, z = 0)"><Real unit="m"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="hand_speed_now" valueReference="23" causality="output" variability="continuous" initial="calculated" description="current hand speed"><Real unit="m/s"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="state" valueReference="110" causality="output" variability="discrete" initial="calculated" description="001 Table 1: 0 stand-by, 1 moving, 2 disassembling, 3 finished (drifting to stand-by)"><Integer/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="tasks_done" valueReference="111" causality="output" variability="discrete" initial="calculated" description="number of work phases completed"><Integer/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="safety_range" valueReference="24" causality="output" variability="discrete" initial="calculated" description="001 Eq. (1): sr2 while working on a rusted screw, else sr1"><Real unit="m"/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="standby_x" valueReference="25" causality="output" variability="discrete" initial="calculated" description="last stand-by point chosen, x"><Real unit="m"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="standby_y" valueReference="26" causality="output" variability="discrete" initial="calculated" description="last stand-by point chosen, y"><Real unit="m"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="standby_z" valueReference="27" causality="output" variability="discrete" initial="calculated" description="last stand-by point chosen, z"><Real unit="m"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="standby_direction" valueReference="112" causality="output" variability="discrete" initial="calculated" description="000 Fig. 5b sector 0..7 of the last stand-by move (sector k covers [45k-22.5, 45k+22.5) deg from +x, counter-clockwise)"><Integer/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="standby_intended" valueReference="113" causality="output" variability="discrete" initial="calculated" description="sector the 000 Sec. III-A rule intended for the last stand-by move (before noise)"><Integer/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="standby_count" valueReference="114" causality="output" variability="discrete" initial="calculated" description="number of stand-by points chosen so far"><Integer/></ScalarVariable>
    <!-- 25 --><ScalarVariable name="standby_offscript" valueReference="115" causality="output" variability="discrete" initial="calculated" description="1 when the last stand-by move ignored the rules"><Integer/></ScalarVariable>
    <!-- 26 --><ScalarVariable name="standby_rule" valueReference="116" causality="output" variability="discrete" initial="calculated" description="rule behind the last stand-by move: 0 none yet, 1 away from the robot (000 Case I), 2 toward the hint (000 Case II), 3 no tasks left"><Integer/></ScalarVariable>
    <!-- parameters -->
    <!-- 27 --><ScalarVariable name="hand_speed" valueReference="40" causality="parameter" variability="fixed" initial="exact" description="mean hand speed of a reach (001 Table 6); peak is 1.875 times this"><Real unit="m/s" min="1e-06" max="10" start="0.1"/></ScalarVariable>
    <!-- 28 --><ScalarVariable name="x0" valueReference="41" causality="parameter" variability="fixed" initial="exact" description="initial hand position x"><Real unit="m" min="-10" max="10" start="0.75"/></ScalarVariable>
    <!-- 29 --><ScalarVariable name="y0" valueReference="42" causality="parameter" variability="fixed" initial="exact" description="initial hand position y"><Real unit="m" min="-10" max="10" start="0.0"/></ScalarVariable>
    <!-- 30 --><ScalarVariable name="z0" valueReference="43" causality="parameter" variability="fixed" initial="exact" description="initial hand position z"><Real unit="m" min="0" max="10" start="0.1"/></ScalarVariable>
    <!-- 31 --><ScalarVariable name="sr1" valueReference="44" causality="parameter" variability="fixed" initial="exact" description="safety range I (001 Table 6)"><Real unit="m" min="1e-06" max="5" start="0.15"/></ScalarVariable>
    <!-- 32 --><ScalarVariable name="sr2" valueReference="45" causality="parameter" variability="fixed" initial="exact" description="safety range II = k_s * sr1 (001 Eq. 1, Table 6); must be >= sr1"><Real unit="m" min="1e-06" max="5" start="0.25"/></ScalarVariable>
    <!-- 33 --><ScalarVariable name="comfort_distance" valueReference="46" causality="parameter" variability="fixed" initial="exact" description="robot tool closer than this to the hand: stand-by move away from it (000 Case I)"><Real unit="m" min="0" max="5" start="0.3"/></ScalarVariable>
    <!-- 34 --><ScalarVariable name="standby_distance" valueReference="47" causality="parameter" variability="fixed" initial="exact" description="mean horizontal length of a stand-by move"><Real unit="m" min="0" max="1" start="0.08"/></ScalarVariable>
    <!-- 35 --><ScalarVariable name="standby_lift" valueReference="48" causality="parameter" variability="fixed" initial="exact" description="the hand rises this much off the task during a stand-by move"><Real unit="m" min="0" max="1" start="0.03"/></ScalarVariable>
    <!-- 36 --><ScalarVariable name="direction_noise" valueReference="49" causality="parameter" variability="fixed" initial="exact" description="standard deviation of the Gaussian heading noise of a stand-by move"><Real unit="rad" min="0" max="3.141592653589793" start="0.08726646259971647"/></ScalarVariable>
    <!-- 37 --><ScalarVariable name="offscript_probability" valueReference="50" causality="parameter" variability="fixed" initial="exact" description="probability that a stand-by move turns 45..180 deg away from the rule (000 Case II rounds 5, 7, 9)"><Real min="0" max="1" start="0.04"/></ScalarVariable>
    <!-- 38 --><ScalarVariable name="work_time_sigma" valueReference="51" causality="parameter" variability="fixed" initial="exact" description="sigma of the mean-preserving lognormal factor on work_time"><Real min="0" max="2" start="0.1"/></ScalarVariable>
    <!-- 39 --><ScalarVariable name="standby_distance_sigma" valueReference="52" causality="parameter" variability="fixed" initial="exact" description="sigma of the mean-preserving lognormal factor on standby_distance"><Real min="0" max="2" start="0.15"/></ScalarVariable>
    <!-- 40 --><ScalarVariable name="speed_sigma" valueReference="53" causality="parameter" variability="fixed" initial="exact" description="sigma of the mean-preserving lognormal factor on the speed of each reach (0: always hand_speed)"><Real min="0" max="2" start="0.0"/></ScalarVariable>
    <!-- 41 --><ScalarVariable name="ws_x_min" valueReference="54" causality="parameter" variability="fixed" initial="exact" description="workspace box, lower x"><Real unit="m" min="-10" max="10" start="-0.3"/></ScalarVariable>
    <!-- 42 --><ScalarVariable name="ws_x_max" valueReference="55" causality="parameter" variability="fixed" initial="exact" description="workspace box, upper x"><Real unit="m" min="-10" max="10" start="1.3"/></ScalarVariable>
    <!-- 43 --><ScalarVariable name="ws_y_min" valueReference="56" causality="parameter" variability="fixed" initial="exact" description="workspace box, lower y"><Real unit="m" min="-10" max="10" start="-0.9"/></ScalarVariable>
    <!-- 44 --><ScalarVariable name="ws_y_max" valueReference="57" causality="parameter" variability="fixed" initial="exact" description="workspace box, upper y"><Real unit="m" min="-10" max="10" start="0.9"/></ScalarVariable>
    <!-- 45 --><ScalarVariable name="ws_z_min" valueReference="58" causality="parameter" variability="fixed" initial="exact" description="workspace box, lower z (>= 0: the table top)"><Real unit="m" min="0" max="10" start="0.0"/></ScalarVariable>
    <!-- 46 --><ScalarVariable name="ws_z_max" valueReference="59" causality="parameter" variability="fixed" initial="exact" description="workspace box, upper z"><Real unit="m" min="0" max="10" start="1.0"/></ScalarVariable>
    <!-- 47 --><ScalarVariable name="seed" valueReference="120" causality="parameter" variability="fixed" initial="exact" description="seed of the instance's own random stream (splitmix64 + xoshiro256**)"><Integer start="1"/></ScalarVariable>
    <!-- outputs added later (indices after the parameters keep the ones above) -->
    <!-- 48 --><ScalarVariable name="next_event_s" valueReference="28" causality="output" variability="discrete" initial="calculated" description="absolute time of the next phase change without a new command (end of the reach, of the work, of the drift to stand-by); 1e30 while the hand rests until a new command"><Real unit="s"/></ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies=""/>
      <Unknown index="24" dependencies=""/>
      <Unknown index="25" dependencies=""/>
      <Unknown index="26" dependencies=""/>
      <Unknown index="48" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="48"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
