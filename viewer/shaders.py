"""GLSL 3.30 core programs of the renderer, one (vertex, fragment) pair per pass.

Coverage compositing (see :mod:`warp_paper.viewer.renderer`): the sheet and the torn edges draw
premultiplied paper (rgb * coverage, coverage) into a cleared target, the background goes under it
at the end, and the overlays are blended over the result.
"""

WORLD_VERTEX = """
#version 330
uniform mat3 u_view;
in vec2 in_position;
void main() {
    gl_Position = vec4((u_view * vec3(in_position, 1.0)).xy, 0.0, 1.0);
}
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

# Per-triangle stress lives in a float texture indexed by gl_PrimitiveID, so the sheet keeps one
# shared vertex per node (indexed drawing) and still shows flat per-element colours.
SHEET_FRAGMENT = """
#version 330
uniform vec3 u_paper;
uniform sampler2D u_grain;
uniform float u_grain_tile;      // world size of one grain tile [m]
uniform float u_grain_strength;  // 0: flat paper
uniform bool u_stress;
uniform sampler2D u_tri_value;   // R32F, row-major by triangle index
uniform sampler2D u_colormap;    // 256 x 1, value -1 .. 1 left to right
uniform float u_value_range;
in vec2 v_uv;                    // rest position [m]
out vec4 f_color;
void main() {
    float grain = texture(u_grain, v_uv / u_grain_tile).r - 0.5;
    vec3 base = u_paper;
    if (u_stress) {
        int width = textureSize(u_tri_value, 0).x;
        float s = texelFetch(u_tri_value, ivec2(gl_PrimitiveID % width, gl_PrimitiveID / width), 0).r;
        if (s < 1e29) {  // larger values mark triangles without an analysed stress
            base = texture(u_colormap, vec2(0.5 + 0.5 * clamp(s / u_value_range, -1.0, 1.0), 0.5)).rgb;
        }
    }
    f_color = vec4(base * (1.0 + u_grain_strength * grain), 1.0);
}
"""

# Erase pass (blend dst *= src): the inner halves scale the paper under them by the mask. Add pass
# (blend dst += src): the outer halves add premultiplied paper where fibres reach into the gap.
TORN_FRAGMENT = """
#version 330
uniform sampler2D u_mask;
uniform vec3 u_paper;
uniform bool u_erase;
in vec2 v_uv;                    // mask coordinates
out vec4 f_color;
void main() {
    float keep = texture(u_mask, v_uv).r;
    f_color = u_erase ? vec4(keep) : vec4(u_paper * keep, keep);
}
"""

FULLSCREEN_VERTEX = """
#version 330
void main() {
    // One triangle covering the viewport, no vertex buffer needed.
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(2.0 * p - 1.0, 0.0, 1.0);
}
"""

# The wireframe, and the background under the sheet (u_color = (background, 1)).
UNIFORM_FRAGMENT = """
#version 330
uniform vec4 u_color;
out vec4 f_color;
void main() {
    f_color = u_color;
}
"""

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
