<?xml version="1.0"?>
<!-- A portrait-format perspective sensor, field of view along the smaller axis, a Gaussian
     reconstruction filter, and a box placed by a matrix. -->
<scene version="3.0.0">
    <integrator type="path"/>

    <sensor type="perspective">
        <float name="fov" value="35"/>
        <string name="fov_axis" value="smaller"/>
        <transform name="to_world">
            <lookat origin="1, 2, 7" target="0, 0.5, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="16"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="24"/>
            <integer name="height" value="32"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>

    <shape type="cube">
        <transform name="to_world">
            <matrix value="0.5 0 -0.5 0   0 0.7 0 0.7   0.5 0 0.5 0   0 0 0 1"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.3, 0.2"/></bsdf>
    </shape>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="5"/>
            <rotate x="1" angle="-90"/>
        </transform>
    </shape>

    <emitter type="point">
        <point name="position" x="2" y="4" z="3"/>
        <rgb name="intensity" value="20"/>
    </emitter>
    <emitter type="constant">
        <rgb name="radiance" value="0.1"/>
    </emitter>
</scene>
