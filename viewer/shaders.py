"""GLSL 3.30 core programs of the renderer, one (vertex, fragment) pair per pass.

Coverage compositing (see :mod:`warp_paper.viewer.renderer`): the sheet draws paper over the
background the target is cleared to, the torn edges blend paper and background by the mask's
coverage, and the overlays are blended over the result.
"""

# The sheet and the torn-edge strips: world positions plus one per-vertex 2D attribute passed on
# to the fragment shader (the sheet: rest position, for the grain; the strips: mask coordinates).
WORLD_UV_VERTEX = """
#version 330
uniform mat3 u_view;
in vec2 in_position;
in vec2 in_uv;
out vec2 v_uv;
void main() {
    gl_Position = vec4((u_view * vec3(in_position, 1.0)).xy, 0.0, 1.0);
    v_uv = in_uv;
}
"""

# The paper: grain in material coordinates. The grain's mipmap level is a uniform (the camera's
# pixel size in grain texels) rather than the derivatives of v_uv: the sheet is drawn at its rest
# scale up to its strain, and the derivatives cost a software rasteriser more than the sampling.
SHEET_FRAGMENT = """
#version 330
uniform vec3 u_paper;
uniform sampler2D u_grain;
uniform float u_grain_tile;      // world size of one grain tile [m]
uniform float u_grain_strength;  // 0: flat paper
uniform float u_grain_lod;       // mipmap level of the grain at the camera's pixel size
in vec2 v_uv;                    // rest position [m]
out vec4 f_color;
void main() {
    float grain = textureLod(u_grain, v_uv / u_grain_tile, u_grain_lod).r - 0.5;
    f_color = vec4(u_paper * (1.0 + u_grain_strength * grain), 1.0);
}
"""

# The stress map, a program of its own (a branch in the paper's shader would cost every frame):
# each triangle's colour (legend.stress_rgb) lives in a float texture indexed by gl_PrimitiveID, so
# the sheet keeps one shared vertex per node (indexed drawing) and still shows flat per-element
# colours.
STRESS_FRAGMENT = """
#version 330
uniform sampler2D u_grain;
uniform float u_grain_tile;
uniform float u_grain_strength;
uniform float u_grain_lod;
uniform sampler2D u_tri_color;   // RGB32F, row-major by triangle index
in vec2 v_uv;
out vec4 f_color;
void main() {
    float grain = textureLod(u_grain, v_uv / u_grain_tile, u_grain_lod).r - 0.5;
    int width = textureSize(u_tri_color, 0).x;
    vec3 base = texelFetch(u_tri_color, ivec2(gl_PrimitiveID % width, gl_PrimitiveID / width), 0).rgb;
    f_color = vec4(base * (1.0 + u_grain_strength * grain), 1.0);
}
"""

# Erase pass (blend dst = src + dst * keep): the inner halves turn the paper under them into
# background where the mask has no fibres, u_color = background. Add pass (blend dst += src, or
# dst -= src): the outer halves turn background into paper by the fibres reaching into the gap,
# u_color = one signed part of (paper - background).
TORN_FRAGMENT = """
#version 330
uniform sampler2D u_mask;
uniform vec3 u_color;
uniform bool u_erase;
in vec2 v_uv;                    // mask coordinates
out vec4 f_color;
void main() {
    float keep = texture(u_mask, v_uv).r;
    f_color = vec4(u_color * (u_erase ? 1.0 - keep : keep), keep);
}
"""

# The sheet with its wireframe, drawn per triangle corner (not per node) in the sheet's own pass:
# a software rasteriser sets a line up for much longer than it fills a triangle's pixels, and a
# second pass over the sheet would shade every pixel twice. Each corner carries its altitude in
# world units (its distance to the opposite side); in the triangle, the interpolated v_edge[c] is
# then the distance to the side opposite corner c (the altitude times the barycentric coordinate),
# in pixels after u_pixels_per_world. Fragments within 1.25 pixels of a side take the wire colour,
# fading with the distance from a quarter pixel on, so an edge is an antialiased line about two
# pixels wide, half from each of its two triangles.
WIRE_UV_VERTEX = """
#version 330
uniform mat3 u_view;
uniform float u_pixels_per_world;
in vec2 in_position;
in vec2 in_uv;
in float in_altitude;
out vec2 v_uv;
noperspective out vec3 v_edge;
void main() {
    gl_Position = vec4((u_view * vec3(in_position, 1.0)).xy, 0.0, 1.0);
    v_uv = in_uv;
    v_edge = vec3(0.0);
    v_edge[gl_VertexID % 3] = in_altitude * u_pixels_per_world;
}
"""

# Appended to the sheet's and the stress map's fragment shaders (with_wire): the wire colour
# blended over f_color as alpha blending would.
WIRE_MIX = """
uniform vec4 u_wire_color;
noperspective in vec3 v_edge;    // distances to the three sides [pixels]
vec4 with_wire(vec4 color) {
    float coverage = clamp(1.25 - min(min(v_edge.x, v_edge.y), v_edge.z), 0.0, 1.0);
    return vec4(mix(color.rgb, u_wire_color.rgb, u_wire_color.a * coverage), color.a);
}
"""


def with_wire(fragment: str) -> str:
    """``fragment`` (a sheet fragment shader: its #version line first, main's closing brace last)
    with the wireframe mixed in: WIRE_MIX after the #version line, f_color passed through it at
    the end of main."""
    lines = fragment.strip().split("\n")
    return "\n".join([lines[0], WIRE_MIX.strip(), *lines[1:-1], "    f_color = with_wire(f_color);", lines[-1]]) + "\n"


# Instanced glyphs: a unit template (x along the axis, y across) placed at a world centre, turned
# to a unit axis and scaled by (length, width) in world metres or in pixels (u_pixels).
GLYPH_VERTEX = """
#version 330
uniform mat3 u_view;
uniform bool u_pixels;
uniform vec2 u_viewport;
in vec2 in_shape;
in vec2 in_center;
in vec2 in_axis;
in vec2 in_size;
in vec4 in_color;
out vec4 v_color;
void main() {
    vec2 across = vec2(-in_axis.y, in_axis.x);
    vec2 offset = in_shape.x * in_size.x * in_axis + in_shape.y * in_size.y * across;
    vec2 clip = u_pixels ? (u_view * vec3(in_center, 1.0)).xy + offset * 2.0 / u_viewport
                         : (u_view * vec3(in_center + offset, 1.0)).xy;
    gl_Position = vec4(clip, 0.0, 1.0);
    v_color = in_color;
}
"""

# Glyphs already placed in world units (glyphs.world_vertices), one vertex array for all.
WORLD_COLOR_VERTEX = """
#version 330
uniform mat3 u_view;
in vec2 in_position;
in vec4 in_color;
out vec4 v_color;
void main() {
    gl_Position = vec4((u_view * vec3(in_position, 1.0)).xy, 0.0, 1.0);
    v_color = in_color;
}
"""

COLOR_FRAGMENT = """
#version 330
in vec4 v_color;
out vec4 f_color;
void main() {
    f_color = v_color;
}
"""

# Screen-space textured quads (the legend), in pixels with the origin at the top-left corner.
PANEL_VERTEX = """
#version 330
uniform vec2 u_viewport;
in vec2 in_pixel;
in vec2 in_uv;
out vec2 v_uv;
void main() {
    gl_Position = vec4(2.0 * in_pixel.x / u_viewport.x - 1.0, 1.0 - 2.0 * in_pixel.y / u_viewport.y, 0.0, 1.0);
    v_uv = in_uv;
}
"""

PANEL_FRAGMENT = """
#version 330
uniform sampler2D u_texture;
in vec2 v_uv;
out vec4 f_color;
void main() {
    f_color = texture(u_texture, v_uv);
}
"""
