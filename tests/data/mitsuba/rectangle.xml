<?xml version="1.0"?>
<!-- A rectangular area light above a grey floor. The light is defined once and referenced. -->
<scene version="3.0.0">
    <default name="eye" value="0, 3, 6"/>
    <default name="target" value="0, 0, 0"/>
    <path value="common"/>
    <include filename="sensor.xml"/>

    <integrator type="path"/>

    <emitter type="area" id="panel">
        <rgb name="radiance" value="6, 5, 4"/>
    </emitter>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="0.75"/>
            <rotate x="1" angle="90"/>
            <translate y="2"/>
        </transform>
        <ref id="panel"/>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="4"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.6, 0.6, 0.6"/>
        </bsdf>
    </shape>
</scene>
