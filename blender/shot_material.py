"""The shot's materials (bpy side): clear coastal water with foam from the data, and sand.

Water: Principled BSDF, IOR 1.333, low roughness, full transmission into a volume that absorbs red first and
scatters a little (turquoise over the shallow seabed, dark where it is deep); Fresnel reflections come with the
BSDF. Foam is the grid's ``foam`` point attribute (0-1, per frame: the crest and its fading trail, see
frame_data.py), broken into patches by a noise, white and rough. Cells the data flags as dry land (the
``swell_land`` point attribute) are sand. Everything reads attributes the evaluated mesh carries, so the shot
renders with no add-on and no Python.
"""

import bpy

SAND = (0.58, 0.5, 0.38, 1.0)
# the water's volume: absorption 0.5/m times (1 - colour) per channel (red 0.45/m, green 0.08/m, blue
# 0.06/m: clear coastal water), and a faint green-blue scatter
ABSORPTION, ABSORPTION_COLOUR = 0.5, (0.1, 0.84, 0.88, 1.0)
SCATTER, SCATTER_COLOUR = 0.15, (0.5, 0.9, 0.85, 1.0)
DEEP_WATER = (0.015, 0.12, 0.13, 1.0)  # EEVEE's opaque water: the colour Cycles' volume gives over the seabed


OWNER = "swell_shot_material"  # custom property: the name the add-on made this material under


def _fresh(name):
    """The add-on's material ``name``, emptied (an artist's material of that name is never touched)."""
    mat = next((m for m in bpy.data.materials if m.get(OWNER) == name), None)
    if mat is None:
        mat = bpy.data.materials.new(name)
        mat[OWNER] = name
    if bpy.app.version < (5, 0, 0):  # always node-based from 5.0 on (the switch is deprecated there)
        mat.use_nodes = True
    mat.node_tree.nodes.clear()
    return mat, mat.node_tree


def _attribute(nt, name):
    node = nt.nodes.new("ShaderNodeAttribute")
    node.attribute_type, node.attribute_name = "GEOMETRY", name
    return node.outputs["Fac"]


def _foam_cover(nt, foam):
    """Where the foam shows: the foam value plus a streaky noise (stretched along the wave's travel) over a
    soft threshold, so foam 1 is mostly white and foam 0.5 scattered patches."""
    link = nt.links.new
    coords = nt.nodes.new("ShaderNodeTexCoord")
    stretch = nt.nodes.new("ShaderNodeMapping")
    stretch.inputs["Scale"].default_value = (2.5, 0.8, 1.0)
    link(coords.outputs["Object"], stretch.inputs["Vector"])
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 0.6
    noise.inputs["Detail"].default_value = 6.0
    link(stretch.outputs["Vector"], noise.inputs["Vector"])
    both = nt.nodes.new("ShaderNodeMath")
    both.operation = "MULTIPLY_ADD"
    link(foam, both.inputs[0])
    both.inputs[1].default_value = 0.65
    link(noise.outputs["Fac"], both.inputs[2])
    cover = nt.nodes.new("ShaderNodeMapRange")
    cover.inputs["From Min"].default_value, cover.inputs["From Max"].default_value = 0.97, 1.12
    link(both.outputs[0], cover.inputs["Value"])
    return cover.outputs["Result"]


def _principled(nt, colour, roughness, **inputs):
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = colour
    bsdf.inputs["Roughness"].default_value = roughness
    for key, value in inputs.items():
        bsdf.inputs[key].default_value = value
    return bsdf.outputs["BSDF"]


def _mix(nt, factor, a, b):
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(factor, mix.inputs[0])
    nt.links.new(a, mix.inputs[1])
    nt.links.new(b, mix.inputs[2])
    return mix.outputs[0]


def _water_surface(nt, water, clear_shadows: bool):
    """``water`` (a BSDF socket) with the foam and the sand mixed in; ``clear_shadows``: shadow rays pass."""
    foam = _principled(nt, (0.9, 0.92, 0.93, 1.0), 0.6)
    surface = _mix(nt, _foam_cover(nt, _attribute(nt, "foam")), water, foam)
    if clear_shadows:
        path = nt.nodes.new("ShaderNodeLightPath")
        clear = nt.nodes.new("ShaderNodeBsdfTransparent").outputs[0]
        surface = _mix(nt, path.outputs["Is Shadow Ray"], surface, clear)
    return _mix(nt, _attribute(nt, "swell_land"), surface, _principled(nt, SAND, 0.9))


def _output(nt, target):
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    out.target = target
    return out


def water_material(name):
    """The water (see module doc), made or remade under ``name``.

    Cycles gets the transmission into the absorbing volume. EEVEE fills a material's volume over the object's
    whole bounding box, which for an open surface is a fog over the water up to the crest tops, so it gets its
    own output instead: the same surface, opaque, with the deep water's colour as its base.
    """
    mat, nt = _fresh(name)
    link = nt.links.new
    cycles = _output(nt, "CYCLES")
    water = _principled(nt, (1.0, 1.0, 1.0, 1.0), 0.03, **{"IOR": 1.333, "Transmission Weight": 1.0})
    # shadow rays pass the water, so sun and sky reach its volume and the seabed (a path tracer finds the
    # light refracted in only as caustics, far too noisily for a few dozen samples)
    link(_water_surface(nt, water, clear_shadows=True), cycles.inputs["Surface"])
    absorb = nt.nodes.new("ShaderNodeVolumeAbsorption")
    absorb.inputs["Color"].default_value, absorb.inputs["Density"].default_value = ABSORPTION_COLOUR, ABSORPTION
    scatter = nt.nodes.new("ShaderNodeVolumeScatter")
    scatter.inputs["Color"].default_value, scatter.inputs["Density"].default_value = SCATTER_COLOUR, SCATTER
    scatter.inputs["Anisotropy"].default_value = 0.3
    volume = nt.nodes.new("ShaderNodeAddShader")
    link(absorb.outputs[0], volume.inputs[0])
    link(scatter.outputs[0], volume.inputs[1])
    link(volume.outputs[0], cycles.inputs["Volume"])
    eevee = _output(nt, "EEVEE")
    deep = _principled(nt, DEEP_WATER, 0.03, IOR=1.333)
    link(_water_surface(nt, deep, clear_shadows=False), eevee.inputs["Surface"])
    return mat


def sand_material(name):
    """Wet sand for the seabed: rough, with a fine bump."""
    mat, nt = _fresh(name)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = SAND
    bsdf.inputs["Roughness"].default_value = 0.9
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 2.0
    bump = nt.nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = 0.3
    nt.links.new(noise.outputs["Fac"], bump.inputs["Height"])
    nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat
