<?xml version="1.0"?>
<!-- Smooth and rough plastic spheres under a uniform sky and a panel light. -->
<scene version="3.0.0">
    <default name="eye" value="0, 1, 5"/>
    <default name="target" value="0, 0.5, 0"/>
    <include filename="common/sensor.xml"/>

    <integrator type="path"/>

    <shape type="sphere">
        <point name="center" x="-0.9" y="0.6" z="0"/>
        <float name="radius" value="0.6"/>
        <bsdf type="roughplastic">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.1"/>
            <rgb name="diffuse_reflectance" value="0.1, 0.2, 0.6"/>
        </bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="0.9" y="0.6" z="0"/>
        <float name="radius" value="0.6"/>
        <bsdf type="plastic">
            <rgb name="diffuse_reflectance" value="0.6, 0.3, 0.1"/>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="5"/><rotate x="1" angle="-90"/></transform>
    </shape>
    <shape type="rectangle">
        <transform name="to_world">
            <scale value="0.6"/><rotate x="1" angle="90"/><translate y="3" z="1"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="12"/></emitter>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.2"/></emitter>
</scene>
