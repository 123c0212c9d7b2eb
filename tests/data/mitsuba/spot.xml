<?xml version="1.0"?>
<!-- A spot light shining down on a box standing on the floor. -->
<scene version="3.0.0">
    <default name="eye" value="3, 3, 5"/>
    <default name="target" value="0, 0.5, 0"/>
    <include filename="common/sensor.xml"/>

    <integrator type="path"/>

    <emitter type="spot">
        <transform name="to_world">
            <lookat origin="0, 4, 0" target="0, 0, 0" up="0, 0, 1"/>
        </transform>
        <rgb name="intensity" value="30"/>
        <float name="cutoff_angle" value="35"/>
    </emitter>

    <shape type="cube">
        <transform name="to_world">
            <scale value="0.5"/>
            <translate y="0.5"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.4, 0.7"/></bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="5"/>
            <rotate x="1" angle="-90"/>
        </transform>
    </shape>
</scene>
