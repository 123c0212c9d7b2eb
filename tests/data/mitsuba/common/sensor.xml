<?xml version="1.0"?>
<!-- A perspective sensor shared by the scenes of this folder. The including file chooses the
     view ($eye, $target) and may override the image size and sample count. -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="res" value="32"/>
    <default name="height" value="24"/>
    <default name="fov" value="40"/>
    <default name="fov_axis" value="x"/>

    <sensor type="perspective">
        <float name="fov" value="$fov"/>
        <string name="fov_axis" value="$fov_axis"/>
        <transform name="to_world">
            <lookat origin="$eye" target="$target" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
</scene>
