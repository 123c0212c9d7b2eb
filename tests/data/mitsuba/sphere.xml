<?xml version="1.0"?>
<!-- A diffuse sphere whose reflectance is given as a spectrum, under a uniform sky. -->
<scene version="3.0.0">
    <default name="eye" value="0, 0, 4"/>
    <default name="target" value="0, 0, 0"/>
    <include filename="common/sensor.xml"/>

    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>

    <shape type="sphere">
        <point name="center" x="0" y="0" z="0"/>
        <float name="radius" value="1"/>
        <bsdf type="diffuse">
            <spectrum name="reflectance" value="400:0.2, 500:0.5, 600:0.8, 700:0.3"/>
        </bsdf>
    </shape>

    <emitter type="constant">
        <spectrum name="radiance" value="1"/>
    </emitter>
</scene>
