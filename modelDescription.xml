<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="SegwayPlant" guid="{11830d85-6c91-5c4d-8128-27aa4a060646}" description="Planar two-wheeled Segway (wheel plus rod) driven by a wheel torque, with the rider&apos;s hold of the rod" version="0.1.0" copyright="Copyright (c) 2026 The segway-fmu developers" license="MIT" generationTool="segway-fmu 0.1.0" generationDateAndTime="2026-12-21T04:35:10Z" variableNamingConvention="flat" numberOfEventIndicators="2">
  <ModelExchange modelIdentifier="SegwayPlant" needsExecutionTool="false" completedIntegratorStepNotNeeded="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true"/>
  <CoSimulation modelIdentifier="SegwayPlant" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="true" maxOutputDerivativeOrder="2" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true"/>
  <UnitDefinitions>
    <Unit name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="kg.m2">
      <BaseUnit kg="1" m="2"/>
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit name="1">
      <BaseUnit/>
    </Unit>
    <Unit name="N.m">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
    </Unit>
    <Unit name="rad/s2">
      <BaseUnit s="-2" rad="1"/>
    </Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Dynamics" description="Which form of the equations of motion the plant integrates">
      <Enumeration>
        <Item name="nonlinear" value="1" description="the full nonlinear equations of motion"/>
        <Item name="linear" value="2" description="the paper&apos;s linear state space about theta = 0 (s&apos; = A s + B T)"/>
        <Item name="small_angle" value="3" description="the paper&apos;s code&apos;s variant: sin(theta) -&gt; theta, cos(theta) -&gt; 1, theta*omega^2 terms kept"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Model events: mode switches, the rider&apos;s hold, the rod turning over"/>
    <Category name="logStatusWarning" description="Calls that returned fmi2Warning"/>
    <Category name="logStatusDiscard" description="Calls that returned fmi2Discard"/>
    <Category name="logStatusError" description="Calls that returned fmi2Error"/>
    <Category name="logStatusFatal" description="Calls that returned fmi2Fatal"/>
    <Category name="logCalls" description="Every FMI function call with its arguments"/>
    <Category name="logAll" description="All of the categories above"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="wheel_mass" valueReference="0" description="M: mass of the wheel and base (positive)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" min="0" start="3.5"/>
    </ScalarVariable>
    <ScalarVariable name="rod_mass" valueReference="1" description="m: mass of the rod (positive)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" min="0" start="2"/>
    </ScalarVariable>
    <ScalarVariable name="wheel_radius" valueReference="2" description="R: wheel radius (positive)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" min="0" start="0.05"/>
    </ScalarVariable>
    <ScalarVariable name="wheel_inertia" valueReference="3" description="I_w: moment of inertia of the wheel (positive)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" min="0" start="0.004375"/>
    </ScalarVariable>
    <ScalarVariable name="rod_inertia" valueReference="4" description="I_r: moment of inertia of the rod about its centre of mass (positive)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" min="0" start="0.02667"/>
    </ScalarVariable>
    <ScalarVariable name="rod_length" valueReference="5" description="l: distance from the axle to the rod&apos;s centre of mass (positive)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" min="0" start="2"/>
    </ScalarVariable>
    <ScalarVariable name="gravity" valueReference="6" description="g: gravitational acceleration (not negative)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" min="0" start="9.81"/>
    </ScalarVariable>
    <ScalarVariable name="torque_ratio" valueReference="7" description="K: the rod receives -K*T when the wheel receives the torque T" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="6"/>
    </ScalarVariable>
    <ScalarVariable name="dynamics" valueReference="8" description="Which form of the equations of motion to integrate" causality="parameter" variability="fixed" initial="exact">
      <Enumeration declaredType="Dynamics" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="torque" valueReference="9" description="T: wheel torque; the rod receives -K*T" causality="input" variability="continuous">
      <Real unit="N.m" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="hold" valueReference="10" description="While true the rider holds the rod: theta stays where it was when the hold began, omega = 0" causality="input" variability="discrete">
      <Boolean start="false"/>
    </ScalarVariable>
    <ScalarVariable name="x" valueReference="11" description="Wheel position" causality="output" variability="continuous" initial="exact">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="v" valueReference="12" description="Wheel velocity" causality="output" variability="continuous" initial="exact">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="theta" valueReference="13" description="Rod tilt from the vertical, positive toward +x" causality="output" variability="continuous" initial="exact">
      <Real unit="rad" start="0.2617993877991494"/>
    </ScalarVariable>
    <ScalarVariable name="omega" valueReference="14" description="Rod tilt rate" causality="output" variability="continuous" initial="exact">
      <Real unit="rad/s" reinit="true" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="15" description="Time derivative of x: v" causality="local" variability="continuous" initial="calculated">
      <Real unit="m/s" derivative="12"/>
    </ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="16" description="Time derivative of v: the wheel&apos;s acceleration" causality="local" variability="continuous" initial="calculated">
      <Real unit="m/s2" derivative="13"/>
    </ScalarVariable>
    <ScalarVariable name="der(theta)" valueReference="17" description="Time derivative of theta: omega (0 while held)" causality="local" variability="continuous" initial="calculated">
      <Real unit="rad/s" derivative="14"/>
    </ScalarVariable>
    <ScalarVariable name="der(omega)" valueReference="18" description="Time derivative of omega: the rod&apos;s angular acceleration (0 while held)" causality="local" variability="continuous" initial="calculated">
      <Real unit="rad/s2" derivative="15"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="12" dependencies="12"/>
      <Unknown index="13" dependencies="13"/>
      <Unknown index="14" dependencies="14"/>
      <Unknown index="15" dependencies="15"/>
    </Outputs>
    <Derivatives>
      <Unknown index="16" dependencies="13"/>
      <Unknown index="17" dependencies="10 11 14 15"/>
      <Unknown index="18" dependencies="11 15"/>
      <Unknown index="19" dependencies="10 11 14 15"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="16" dependencies="13"/>
      <Unknown index="17" dependencies="1 2 3 4 5 6 7 8 9 10 11 14 15"/>
      <Unknown index="18" dependencies="11 15"/>
      <Unknown index="19" dependencies="1 2 3 4 5 6 7 8 9 10 11 14 15"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
