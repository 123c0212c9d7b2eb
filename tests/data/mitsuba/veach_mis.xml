<?xml version="1.0"?>
<!-- Veach's multiple-importance-sampling scene (Veach 1997, section 9.2.4), written from its
     description: four glossy plates of increasing roughness (GGX alpha 0.005 to 0.1, far to near),
     each tilted so that it reflects the row of four spherical lights towards the camera; the
     lights' radii grow 0.03 to 0.9 with radiance falling as 1 / r^2 (equal power); a fifth,
     larger light above the camera lights the rest of the scene. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="192"/>
    <default name="height" value="128"/>
    <default name="max_depth" value="-1"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="40"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 4, 14" target="0, -0.2, 0.3" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="$spp"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <shape type="rectangle"> <!-- plate 1: alpha 0.005 -->
        <transform name="to_world"><matrix value="4 0 0 0  0 0.1507 0.9766 -0.4  0 -0.6836 0.2153 -1.2  0 0 0 1"/></transform>
        <bsdf type="roughplastic">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.005"/>
            <float name="int_ior" value="1.5"/>
            <rgb name="diffuse_reflectance" value="0.05"/>
        </bsdf>
    </shape>
    <shape type="rectangle"> <!-- plate 2: alpha 0.02 -->
        <transform name="to_world"><matrix value="4 0 0 0  0 0.0769 0.994 -0.75  0 -0.6958 0.1098 0.3  0 0 0 1"/></transform>
        <bsdf type="roughplastic">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.02"/>
            <float name="int_ior" value="1.5"/>
            <rgb name="diffuse_reflectance" value="0.05"/>
        </bsdf>
    </shape>
    <shape type="rectangle"> <!-- plate 3: alpha 0.05 -->
        <transform name="to_world"><matrix value="4 0 0 0  0 0.0263 0.9993 -1.1  0 -0.6995 0.0376 1.8  0 0 0 1"/></transform>
        <bsdf type="roughplastic">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.05"/>
            <float name="int_ior" value="1.5"/>
            <rgb name="diffuse_reflectance" value="0.05"/>
        </bsdf>
    </shape>
    <shape type="rectangle"> <!-- plate 4: alpha 0.1 -->
        <transform name="to_world"><matrix value="4 0 0 0  0 -0.0173 0.9997 -1.45  0 -0.6998 -0.0247 3.3  0 0 0 1"/></transform>
        <bsdf type="roughplastic">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.1"/>
            <float name="int_ior" value="1.5"/>
            <rgb name="diffuse_reflectance" value="0.05"/>
        </bsdf>
    </shape>

    <shape type="sphere"> <!-- radius 0.03: radiance 0.8 / r^2, so all four emit the same power -->
        <point name="center" x="-3.75" y="1.6" z="-3.5"/>
        <float name="radius" value="0.03"/>
        <emitter type="area"><rgb name="radiance" value="888.89"/></emitter>
    </shape>
    <shape type="sphere"> <!-- radius 0.1: radiance 0.8 / r^2, so all four emit the same power -->
        <point name="center" x="-1.25" y="1.6" z="-3.5"/>
        <float name="radius" value="0.1"/>
        <emitter type="area"><rgb name="radiance" value="80"/></emitter>
    </shape>
    <shape type="sphere"> <!-- radius 0.3: radiance 0.8 / r^2, so all four emit the same power -->
        <point name="center" x="1.25" y="1.6" z="-3.5"/>
        <float name="radius" value="0.3"/>
        <emitter type="area"><rgb name="radiance" value="8.8889"/></emitter>
    </shape>
    <shape type="sphere"> <!-- radius 0.9: radiance 0.8 / r^2, so all four emit the same power -->
        <point name="center" x="3.75" y="1.6" z="-3.5"/>
        <float name="radius" value="0.9"/>
        <emitter type="area"><rgb name="radiance" value="0.98765"/></emitter>
    </shape>

    <shape type="sphere"> <!-- the fifth light -->
        <point name="center" x="0" y="8" z="10"/>
        <float name="radius" value="0.5"/>
        <emitter type="area"><rgb name="radiance" value="30"/></emitter>
    </shape>

    <bsdf type="diffuse" id="backdrop"><rgb name="reflectance" value="0.4"/></bsdf>
    <shape type="rectangle"> <!-- floor -->
        <transform name="to_world"><scale value="20"/><rotate x="1" angle="-90"/>
            <translate y="-4"/></transform>
        <ref id="backdrop"/>
    </shape>
    <shape type="rectangle"> <!-- back wall -->
        <transform name="to_world"><scale value="20"/><translate z="-8"/></transform>
        <ref id="backdrop"/>
    </shape>
</scene>
