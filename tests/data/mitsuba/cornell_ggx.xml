<?xml version="1.0"?>
<!-- A Cornell-style box with a rough GGX metal sphere and a diffuse block, lit by a ceiling
     panel: the speed benchmark's scene (pyclrender bench render - -xml), and a glossy check. -->
<scene version="3.0.0">
    <default name="eye" value="0, 0, 3.4"/>
    <default name="target" value="0, 0, 0"/>
    <default name="fov_axis" value="y"/>
    <default name="fov" value="38"/>
    <default name="height" value="32"/>
    <include filename="common/sensor.xml"/>

    <integrator type="path"/>

    <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.73"/></bsdf>
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.63, 0.065, 0.05"/></bsdf>
    <bsdf type="diffuse" id="green"><rgb name="reflectance" value="0.14, 0.45, 0.091"/></bsdf>
    <bsdf type="roughconductor" id="metal">
        <string name="distribution" value="ggx"/>
        <float name="alpha" value="0.15"/>
        <string name="material" value="none"/>
        <rgb name="specular_reflectance" value="0.9, 0.9, 0.85"/>
    </bsdf>

    <shape type="rectangle"> <!-- floor -->
        <transform name="to_world"><rotate x="1" angle="-90"/><translate y="-1"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle"> <!-- ceiling -->
        <transform name="to_world"><rotate x="1" angle="90"/><translate y="1"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle"> <!-- back -->
        <transform name="to_world"><translate z="-1"/></transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle"> <!-- left -->
        <transform name="to_world"><rotate y="1" angle="90"/><translate x="-1"/></transform>
        <ref id="red"/>
    </shape>
    <shape type="rectangle"> <!-- right -->
        <transform name="to_world"><rotate y="1" angle="-90"/><translate x="1"/></transform>
        <ref id="green"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="0.35" y="-0.6" z="0.1"/>
        <float name="radius" value="0.4"/>
        <ref id="metal"/>
    </shape>
    <shape type="cube">
        <transform name="to_world">
            <scale x="0.25" y="0.5" z="0.25"/><rotate y="1" angle="20"/>
            <translate x="-0.4" y="-0.5" z="-0.3"/>
        </transform>
        <ref id="white"/>
    </shape>
    <shape type="rectangle"> <!-- lamp -->
        <transform name="to_world">
            <scale value="0.25"/><rotate x="1" angle="90"/><translate y="0.99"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="17, 12, 4"/></emitter>
    </shape>
</scene>
