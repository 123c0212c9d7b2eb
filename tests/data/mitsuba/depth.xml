<?xml version="1.0"?>
<!-- A closed box lit by a ceiling panel; the integrator's depth is a parameter ($depth), so the
     same file renders direct light only (depth 2) or more bounces. -->
<scene version="3.0.0">
    <default name="depth" value="3"/>
    <default name="eye" value="0, 0, 2.9"/>
    <default name="target" value="0, 0, 0"/>
    <include filename="common/sensor.xml"/>

    <integrator type="path">
        <integer name="max_depth" value="$depth"/>
    </integrator>

    <bsdf type="diffuse" id="white"><rgb name="reflectance" value="0.7"/></bsdf>
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.6, 0.1, 0.1"/></bsdf>
    <bsdf type="diffuse" id="green"><rgb name="reflectance" value="0.1, 0.5, 0.1"/></bsdf>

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
    <shape type="rectangle"> <!-- lamp -->
        <transform name="to_world">
            <scale value="0.3"/><rotate x="1" angle="90"/><translate y="0.99"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="15"/></emitter>
    </shape>
</scene>
