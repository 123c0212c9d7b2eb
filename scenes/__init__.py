"""Built-in scenes, procedural where possible; shipped inside the package as pyclrender.scenes."""
