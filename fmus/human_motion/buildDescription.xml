<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="human_motion">
    <SourceFileSet language="C99">
      <SourceFile name="model.c"/>
      <SourceFile name="fmi2_cs.c"/>
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
