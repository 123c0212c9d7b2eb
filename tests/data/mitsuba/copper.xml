<?xml version="1.0"?>
<!-- A rough copper sphere (named conductor) on a diffuse floor, under a sky and a small panel. -->
<scene version="3.0.0">
    <default name="eye" value="0, 1.5, 5"/>
    <default name="target" value="0, 0.3, 0"/>
    <include filename="common/sensor.xml"/>

    <integrator type="path"/>

    <bsdf type="roughconductor" id="copper">
        <string name="material" value="Cu"/>
        <string name="distribution" value="ggx"/>
        <float name="alpha" value="0.2"/>
    </bsdf>

    <shape type="sphere">
        <point name="center" x="0" y="0.8" z="0"/>
        <float name="radius" value="0.8"/>
        <ref id="copper"/>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="5"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="0.5"/>
            <rotate x="1" angle="90"/>
            <translate x="1" y="3" z="1"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="20"/></emitter>
    </shape>

    <emitter type="constant">
        <rgb name="radiance" value="0.3, 0.35, 0.4"/>
    </emitter>
</scene>
